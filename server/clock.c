/* clock: the scheduler's real or virtual clock (see clock.h). */
#include "clock.h"

#include "tp_err.h"

#include <ctype.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/time.h>
#include <time.h>

void clk_init(struct clk *c, double real_now, double virt_start, double speed)
{
  c->real0 = real_now;
  c->virt0 = virt_start > 0 ? virt_start : real_now;
  c->speed = speed > 0 ? speed : 1.0;
}

double clk_map(const struct clk *c, double real_t) { return c->virt0 + c->speed * (real_t - c->real0); }

double clk_unmap(const struct clk *c, double virt_t) { return c->real0 + (virt_t - c->virt0) / c->speed; }

double clk_real_now(void)
{
  struct timeval tv;
  gettimeofday(&tv, NULL);
  return (double)tv.tv_sec + tv.tv_usec / 1e6;
}

double clk_now(const struct clk *c) { return clk_map(c, clk_real_now()); }

/* n decimal digits at *p into *v; 0 or -1. */
static int digits(const char **p, int n, int *v)
{
  int x = 0;
  for (int i = 0; i < n; i++) {
    if (!isdigit((unsigned char)(*p)[i])) return -1;
    x = x * 10 + ((*p)[i] - '0');
  }
  *p += n;
  *v = x;
  return 0;
}

int clk_parse_start(const char *s, double *out)
{
  *out = 0;
  if (!s || !*s) return 0;
  const char *p = s;
  int all_num = 1;
  for (const char *q = s; *q; q++)
    if (!isdigit((unsigned char)*q) && *q != '.') all_num = 0;
  if (all_num) {
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (errno || *end || v <= 0) return TP_EINVAL;
    *out = v;
    return 0;
  }
  int Y, M, D, h, m, sec = 0;
  if (digits(&p, 4, &Y) || *p++ != '-' || digits(&p, 2, &M) || *p++ != '-' || digits(&p, 2, &D)) return TP_EINVAL;
  if ((*p != 'T' && *p != ' ') || (p++, digits(&p, 2, &h)) || *p++ != ':' || digits(&p, 2, &m)) return TP_EINVAL;
  double frac = 0;
  if (*p == ':') {
    p++;
    if (digits(&p, 2, &sec)) return TP_EINVAL;
    if (*p == '.') {
      char *end;
      frac = strtod(p, &end);
      if (end == p + 1) return TP_EINVAL;
      p = end;
    }
  }
  int off = 0;
  if (*p == 'Z') p++;
  else if (*p == '+' || *p == '-') {
    int sign = *p == '-' ? -1 : 1, oh, om;
    p++;
    if (digits(&p, 2, &oh)) return TP_EINVAL;
    if (*p == ':') p++;
    if (digits(&p, 2, &om)) return TP_EINVAL;
    off = sign * (oh * 3600 + om * 60);
  } else return TP_EINVAL;
  if (*p || M < 1 || M > 12 || D < 1 || D > 31 || h > 23 || m > 59 || sec > 60) return TP_EINVAL;
  struct tm tm;
  memset(&tm, 0, sizeof tm);
  tm.tm_year = Y - 1900;
  tm.tm_mon = M - 1;
  tm.tm_mday = D;
  tm.tm_hour = h;
  tm.tm_min = m;
  tm.tm_sec = sec;
  time_t t = timegm(&tm);
  if (t == (time_t)-1) return TP_EINVAL;
  *out = (double)t + frac - off;
  return 0;
}
