/* sched: fifo, priority and peak-aware picks over an explicit state (see sched.h). */
#include "sched.h"

#include "peak.h"
#include "tp_err.h"

#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

void sched_state_init(struct sched_state *s, int slots)
{
  memset(s, 0, sizeof *s);
  s->policy = SCHED_POL_PEAK;
  clk_init(&s->clk, 0, 0, 1);   /* the identity: real time (no clock read here) */
  s->slots = slots;
  s->beta = 1.5;
  s->od_share = SCHED_OD_START;
  s->step_s = 900;
  s->age_s = SCHED_AGE_S;
  s->default_service_s = 120;
  s->high_s = SCHED_HIGH_S;
  s->hit_target = SCHED_HIT_TARGET;
}

static const char *const names[] = {"peak-aware", "fifo", "priority"};

int sched_policy_parse(const char *name, enum sched_policy *out)
{
  for (int i = 0; i < 3; i++)
    if (!strcmp(name, names[i])) { *out = (enum sched_policy)i; return 0; }
  return TP_EINVAL;
}

const char *sched_policy_name(enum sched_policy p) { return (unsigned)p < 3 ? names[p] : "?"; }

void sched_observe_prefetch(struct sched_state *s, double t, double service_s)
{
  if (s->pf_at > 0 && t > s->pf_at) s->pf_sum *= exp(-(t - s->pf_at) / SCHED_PF_TAU_S);
  if (t > s->pf_at) s->pf_at = t;
  s->pf_sum += service_s;
}

double sched_prefetch_load(const struct sched_state *s, double t)
{
  double dt = t > s->pf_at ? t - s->pf_at : 0;
  return s->pf_sum * exp(-dt / SCHED_PF_TAU_S) / SCHED_PF_TAU_S;
}

void sched_observe_call(struct sched_state *s, int miss)
{
  s->od_share += ((miss ? 1.0 : 0.0) - s->od_share) / SCHED_OD_WINDOW;
}

void sched_observe_service(struct sched_state *s, const char *profile, double seconds)
{
  if (!(seconds > 0)) return;
  struct sched_prof *p = NULL;
  for (int i = 0; i < s->nprof; i++)
    if (!strcmp(s->prof[i].name, profile)) p = &s->prof[i];
  if (!p) {
    if (s->nprof >= SCHED_PROFILES) return;
    p = &s->prof[s->nprof++];
    snprintf(p->name, sizeof p->name, "%s", profile);
    p->n = 0;
    p->service_s = 0;
  }
  p->n++;
  double w = p->n < 20 ? 1.0 / (double)p->n : 1.0 / 20;
  p->service_s += w * (seconds - p->service_s);
}

static double od_service(const struct sched_state *s);

double sched_service(const struct sched_state *s, const char *profile)
{
  if (!profile) return od_service(s);
  for (int i = 0; i < s->nprof; i++)
    if (!strcmp(s->prof[i].name, profile)) return s->prof[i].service_s;
  return s->default_service_s;
}

/* The mean service time an on-demand job is expected to take: the mean of the measured
 * profiles weighted by their runs (the default if none is measured). */
static double od_service(const struct sched_state *s)
{
  double t = 0, n = 0;
  for (int i = 0; i < s->nprof; i++) {
    t += s->prof[i].service_s * (double)s->prof[i].n;
    n += (double)s->prof[i].n;
  }
  return n > 0 ? t / n : s->default_service_s;
}

static long step_of(const struct sched_state *s, double t)
{
  if (s->nsteps <= 0 || s->step_s <= 0) return -1;
  double k = floor((t - s->step0) / s->step_s);
  return k < 0 || k >= s->nsteps ? -1 : (long)k;
}

int sched_behind(const struct sched_state *s) { return s->hit_target > 0 && s->od_share > 1 - s->hit_target; }

static int reserve_step(const struct sched_state *s, long k, double svc)
{
  if (k < 0 || !s->peak[k]) return 0;
  double a = s->upper[k] / s->step_s * s->od_share * svc;   /* offered on-demand load, slots */
  if (!(a > 0)) return 0;   /* no evidence yet that calls need jobs */
  double r = ceil(a + s->beta * sqrt(a)), cap = s->slots > 1 ? s->slots - 1 : s->slots;
  /* prefetch keeps the slots its arriving work needs: a reservation that starved it would turn
   * the prefetch into the on-demand work it is reserved for */
  double keep = ceil(sched_prefetch_load(s, s->now) - 1e-9);
  if (s->slots - keep < cap) cap = s->slots - keep;
  /* but one slot stays reserved whatever the arriving prefetch and however small a: it is what
   * lets an on-demand request in a peak start at once (latency ~ one run) instead of waiting for
   * a slot to free (W > 1: one slot alone is never reserved) */
  if (s->slots > 1) {
    if (cap < 1) cap = 1;
    if (r < 1) r = 1;
  }
  if (cap < 0) cap = 0;
  return r > cap ? (int)cap : (int)r;
}

int sched_reserve(const struct sched_state *s, double t) { return reserve_step(s, step_of(s, t), od_service(s)); }

int sched_reserve_max(const struct sched_state *s, double t0, double t1)
{
  double svc = od_service(s);
  int r = reserve_step(s, step_of(s, t0), svc);
  for (double t = s->step0 + (floor((t0 - s->step0) / s->step_s) + 1) * s->step_s; t < t1; t += s->step_s) {
    long k = step_of(s, t);
    if (k < 0) break;
    int x = reserve_step(s, k, svc);
    if (x > r) r = x;
  }
  return r;
}

double sched_next_peak(const struct sched_state *s, double t)
{
  long k = step_of(s, t), gap = s->step_s > 0 ? (long)ceil(SCHED_PEAK_GAP_S / s->step_s) : 1;
  if (k < 0) k = t < s->step0 ? -1 : s->nsteps;
  long off = 0;   /* off-peak steps just before i (steps before the forecast count as off-peak) */
  for (long i = 0; i < s->nsteps; i++) {
    if (i > k && s->peak[i] && (i == off || off >= gap)) return s->step0 + i * s->step_s;
    off = s->peak[i] ? 0 : off + 1;
  }
  return 0;
}

/* A job's queue time on the scheduler's clock (the queue keeps real Unix times). */
static double created(const struct sched_state *s, const struct jobq_job *j) { return clk_map(&s->clk, j->created_at); }

double sched_deadline(const struct sched_state *s, const struct jobq_job *j)
{
  double c = created(s, j);
  if (j->urgency == JOBQ_URG_STAT) return c;          /* wanted now: its request comes in minutes */
  double d = 0;
  if (j->wanted_at > 0) d = j->wanted_at;   /* the requested time: already on the scheduler's clock */
  else {
    d = sched_next_peak(s, c);
    if (!(d > 0)) d = c + 86400.0;
  }
  if (j->urgency == JOBQ_URG_HIGH && c + s->high_s < d) d = c + s->high_s;
  return d;
}

static int older(const struct jobq_job *a, const struct jobq_job *b)
{
  if (a->created_at != b->created_at) return a->created_at < b->created_at;
  return a->id < b->id;
}

static int pick_fifo(const struct jobq_job *v, size_t n)
{
  size_t best = 0;
  for (size_t i = 1; i < n; i++)
    if (older(&v[i], &v[best])) best = i;
  return (int)best;
}

static int pick_priority(const struct jobq_job *v, size_t n)
{
  size_t best = 0;
  for (size_t i = 1; i < n; i++) {
    const struct jobq_job *a = &v[i], *b = &v[best];
    if (a->cls != b->cls ? a->cls == JOBQ_ON_DEMAND : older(a, b)) best = i;
  }
  return (int)best;
}

/* The job's deadline is only the guess of the next peak: no requested time, and neither STAT nor
 * HIGH (sched_deadline). */
static int guessed(const struct jobq_job *j)
{
  return !(j->wanted_at > 0) && j->urgency != JOBQ_URG_STAT && j->urgency != JOBQ_URG_HIGH;
}

static int pick_peak(const struct sched_state *s, const struct jobq_job *v, size_t n)
{
  int best = -1;
  for (size_t i = 0; i < n; i++)   /* on-demand: the oldest, whatever the reservation */
    if (v[i].cls == JOBQ_ON_DEMAND && (best < 0 || older(&v[i], &v[best]))) best = (int)i;
  if (best >= 0) return best;
  int best_aged = 0, behind = sched_behind(s);
  double best_slack = 0;
  for (size_t i = 0; i < n; i++) {
    const struct jobq_job *j = &v[i];
    double svc = sched_service(s, j->profile);
    int aged = s->now - created(s, j) >= s->age_s;
    /* prefetch keeps out of the r reserved slots, and while r > 0 one of them stays idle
     * whatever on-demand work runs in the others: an on-demand request then starts at once
     * (a slot running one is no slot for the next); only an aged job may take them (the
     * starvation bound) */
    /* prefetch behind its target: the requests that miss are for the queued jobs (a miss raises
     * the job it asks for), so the next-peak deadline of a job without a requested time or
     * STAT/HIGH understates when it is wanted, and a slot kept idle delays the same work, which
     * comes back as the request the slot was kept for: such a job ignores the reservation (a
     * job with a real deadline keeps to it) */
    int r = behind && guessed(j) ? 0 : sched_reserve_max(s, s->now, s->now + svc), keep = r;
    if (r > 0 && s->busy_on_demand + 1 > keep) keep = s->busy_on_demand + 1;
    if (!aged && s->busy_prefetch + 1 > s->slots - keep) continue;
    /* slack in whole forecast steps: deadlines are step starts and run times vary by more than the
     * seconds between profiles' means, so slacks within one step are equal (else every job of
     * the longer profile would go before any of the shorter, whatever their ages) */
    double slack = s->step_s > 0 ? floor((sched_deadline(s, j) - s->now - svc) / s->step_s) : sched_deadline(s, j) - s->now - svc;
    int better;
    if (best < 0) better = 1;
    else if (aged != best_aged) better = aged;           /* aged jobs first: the starvation bound */
    else if (aged) better = older(j, &v[best]);
    else if (slack != best_slack) better = slack < best_slack;
    else better = older(&v[best], j);                   /* equal slack: the newer (see sched.h) */
    if (better) { best = (int)i; best_aged = aged; best_slack = slack; }
  }
  return best;
}

int sched_pick(void *state, const struct jobq_job *v, size_t n)
{
  const struct sched_state *s = state;
  if (!n) return -1;
  if (!s) return pick_priority(v, n);
  switch (s->policy) {
  case SCHED_POL_FIFO: return pick_fifo(v, n);
  case SCHED_POL_PRIORITY: return pick_priority(v, n);
  case SCHED_POL_PEAK: break;
  }
  return pick_peak(s, v, n);
}

/* n digits of s as a number, or -1. */
static int digits(const char *s, int n)
{
  int v = 0;
  for (int i = 0; i < n; i++) {
    if (!isdigit((unsigned char)s[i])) return -1;
    v = v * 10 + (s[i] - '0');
  }
  return v;
}

/* s without its leading and trailing spaces (DICOM pads to even length) into buf. */
static const char *trimmed(const char *s, char *buf, size_t n)
{
  if (!s) s = "";
  while (*s == ' ') s++;
  size_t k = strlen(s);
  while (k && s[k - 1] == ' ') k--;
  if (k >= n) k = n - 1;
  memcpy(buf, s, k);
  buf[k] = 0;
  return buf;
}

int sched_dicom_time(const char *da, const char *tm, const char *offset, const char *tz, double *out)
{
  char d[32], t[32], z[32];
  trimmed(da, d, sizeof d);
  trimmed(tm, t, sizeof t);
  trimmed(offset, z, sizeof z);
  if (!d[0] && !t[0]) return TP_ENOENT;
  if (strlen(d) != 8) return TP_EINVAL;                 /* DA: YYYYMMDD (a time alone has no day) */
  int y = digits(d, 4), mo = digits(d + 4, 2), dd = digits(d + 6, 2), h = 0, mi = 0, se = 0;
  if (y < 1900 || mo < 1 || dd < 1) return TP_EINVAL;
  if (t[0]) {
    /* TM: HH, HHMM, HHMMSS, HHMMSS.F..., or the older HH:MM:SS */
    char c[32];
    size_t k = 0;
    for (const char *p = t; *p && k + 1 < sizeof c; p++)
      if (!(*p == ':' && (p - t == 2 || p - t == 5))) c[k++] = *p;
    c[k] = 0;
    char *frac = strchr(c, '.');
    if (frac) {
      size_t nf = strlen(frac + 1);
      if (nf < 1 || nf > 6 || digits(frac + 1, (int)nf) < 0 || strlen(c) - nf - 1 != 6) return TP_EINVAL;
      *frac = 0;
    }
    size_t n = strlen(c);
    if (n != 2 && n != 4 && n != 6) return TP_EINVAL;
    h = digits(c, 2);
    mi = n >= 4 ? digits(c + 2, 2) : 0;
    se = n >= 6 ? digits(c + 4, 2) : 0;
    if (h < 0 || h > 23 || mi < 0 || mi > 59 || se < 0 || se > 60) return TP_EINVAL;
    if (se == 60) se = 59;                              /* a leap second: the second before */
  }
  if (!z[0]) return peak_local_time(tz, y, mo, dd, h, mi, se, out);
  /* (0008,0201) Timezone Offset From UTC: +HHMM or -HHMM, the zone the dataset's times are in */
  if (strlen(z) != 5 || (z[0] != '+' && z[0] != '-')) return TP_EINVAL;
  int zh = digits(z + 1, 2), zm = digits(z + 3, 2);
  if (zh < 0 || zh > 14 || zm < 0 || zm > 59) return TP_EINVAL;
  struct tm u = {0};
  u.tm_year = y - 1900;
  u.tm_mon = mo - 1;
  u.tm_mday = dd;
  u.tm_hour = h;
  u.tm_min = mi;
  u.tm_sec = se;
  time_t v = timegm(&u);
  if (v == (time_t)-1 || u.tm_mon != mo - 1 || u.tm_mday != dd) return TP_EINVAL;   /* 30 February */
  *out = (double)v - (z[0] == '-' ? -1 : 1) * (zh * 3600.0 + zm * 60.0);
  return 0;
}
