/* peak: the daily call-peak model (see peak.h for the model and its formulas).
 *
 * DESIGN. Sums per (day type, bin): S (decayed calls), Q (decayed squared calls per exposure,
 * for the variance-to-mean ratio) and E (decayed exposure, days), all referred to the time of
 * the last fold (ref). Folding a day multiplies every sum by 2^(-(t - ref) / half_life) and adds
 * the day's counts and exposure (from its steps: 0, 1 or 2 per bin, see peak.h). Queries read
 * the sums as they stand: between folds the decay is frozen, which errs by less than a day's
 * decay (2.5 % at 28 days). The dedupe keeps, per (series, requester) key, the time its last call
 * was counted, in two generations of PEAK_DEDUP_S each (linear probing, no deletions): a key is a
 * duplicate if either generation holds it within the window; each new generation clears the
 * older table, whose keys are past the window by then. Calls come sorted by time. */
#include "peak.h"

#include "tp_err.h"

#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

struct dedup { uint64_t key; double at; };

struct peak_model {
  struct peak_cfg cfg;
  double prior[PEAK_NTYPES][PEAK_BINS];
  double S[PEAK_NTYPES][PEAK_BINS], Q[PEAK_NTYPES][PEAK_BINS], E[PEAK_NTYPES][PEAK_BINS];
  double ref;                        /* time the decayed sums refer to (0: none yet) */
  int have_day;
  struct peak_day day;               /* the day being counted */
  double cur[PEAK_BINS];             /* its counts so far */
  double until;                      /* observe reached this time */
  long seen, counted;
  double weekday_avg;                /* average bin mean of the weekday (for peak_is_peak) */
  struct dedup tab[PEAK_DEDUP_SLOTS];  /* two generations of keys, PEAK_DEDUP_S each */
  struct dedup *cur_tab, *prev;      /* halves of tab */
  double gen_start;                  /* when the current generation began */
};

/* The weekday's share of calls per local hour, in percent (sum 100): 8-17 h 77.0 %, 10-11 h 10.1 %
 * (the busiest hour), 12-13 h the noon dip, 17-22 h about 2 %/h, 22-7 h about 1 %/h. */
static const double weekday_pct[24] = {
  1.0, 0.8, 0.7, 0.7, 0.7, 0.8, 1.0, 2.8,     /* 0-8 h: 8.5 */
  7.0, 9.5, 10.1, 9.5, 6.5, 8.0, 9.0, 9.0, 8.4, /* 8-17 h: 77.0 */
  3.5, 2.5, 2.0, 2.0, 1.8, 1.5, 1.2,          /* 17-24 h: 14.5 */
};

void peak_cfg_defaults(struct peak_cfg *c)
{
  memset(c, 0, sizeof *c);
  c->prior_weight = 2.0;
  c->half_life_days = 28.0;
  c->daily_calls = 400.0;
  c->z = 1.645;
}

void peak_prior_default(double daily_calls, double out[PEAK_NTYPES][PEAK_BINS])
{
  /* Saturday: half the weekday's shape, half flat, 35 % of its volume; Sunday and holidays:
   * 40 % shape, 60 % flat, 25 % of the volume */
  static const double mix[PEAK_NTYPES] = {1.0, 0.5, 0.4}, vol[PEAK_NTYPES] = {1.0, 0.35, 0.25};
  for (int t = 0; t < PEAK_NTYPES; t++)
    for (int b = 0; b < PEAK_BINS; b++) {
      double share = mix[t] * weekday_pct[b / 4] / 100.0 + (1 - mix[t]) / 24.0;  /* of the day, per hour */
      out[t][b] = daily_calls * vol[t] * share / 4.0;
    }
}

static pthread_mutex_t tz_mu = PTHREAD_MUTEX_INITIALIZER;

static int is_holiday(const struct peak_cfg *c, int ymd)
{
  for (int i = 0; i < c->nholidays; i++)
    if (c->holidays[i] == ymd) return 1;
  return 0;
}

int peak_day_of(const struct peak_cfg *c, double t, struct peak_day *out)
{
  int rc = 0;
  char old[256] = "";
  int had_old = 0;
  pthread_mutex_lock(&tz_mu);
  /* the zone already in TZ (the server sets it once at start-up, before its threads): no
   * setenv, which would race with getenv in other threads */
  const char *cur = getenv("TZ");
  int switch_tz = c->tz[0] && !(cur && !strcmp(cur, c->tz));
  if (switch_tz) {
    if (cur && strlen(cur) < sizeof old) { strcpy(old, cur); had_old = 1; }
    setenv("TZ", c->tz, 1);
  }
  tzset();
  time_t tt = (time_t)floor(t);
  struct tm tm;
  if (!localtime_r(&tt, &tm)) { rc = TP_EINVAL; goto done; }
  out->ymd = (tm.tm_year + 1900) * 10000 + (tm.tm_mon + 1) * 100 + tm.tm_mday;
  out->type = tm.tm_wday == 0 || is_holiday(c, out->ymd) ? PEAK_SUNDAY : tm.tm_wday == 6 ? PEAK_SATURDAY : PEAK_WEEKDAY;
  struct tm m0 = tm;
  m0.tm_hour = m0.tm_min = m0.tm_sec = 0;
  m0.tm_isdst = -1;
  struct tm m1 = m0;
  m1.tm_mday += 1;
  time_t s0 = mktime(&m0), s1 = mktime(&m1);
  if (s0 == (time_t)-1 || s1 == (time_t)-1 || s1 <= s0) { rc = TP_EINVAL; goto done; }
  out->start = (double)s0;
  out->end = (double)s1;
  out->nsteps = (int)((s1 - s0 + 450) / 900);
  if (out->nsteps > PEAK_DAY_STEPS_MAX || out->nsteps < 1) { rc = TP_EINVAL; goto done; }
  for (int i = 0; i < out->nsteps; i++) {
    time_t st = s0 + (time_t)i * 900;
    struct tm x;
    if (!localtime_r(&st, &x)) { rc = TP_EINVAL; goto done; }
    out->bin[i] = (unsigned char)((x.tm_hour * 60 + x.tm_min) / 15);
  }
done:
  if (switch_tz) {
    if (had_old) setenv("TZ", old, 1);
    else unsetenv("TZ");
    tzset();
  }
  pthread_mutex_unlock(&tz_mu);
  return rc;
}

int peak_local_time(const char *tz, int year, int month, int day, int hour, int minute, int second, double *out)
{
  int rc = 0;
  char old[256] = "";
  int had_old = 0;
  pthread_mutex_lock(&tz_mu);
  const char *cur = getenv("TZ");   /* as peak_day_of: no setenv when the zone is already set */
  int switch_tz = tz && tz[0] && !(cur && !strcmp(cur, tz));
  if (switch_tz) {
    if (cur && strlen(cur) < sizeof old) { strcpy(old, cur); had_old = 1; }
    setenv("TZ", tz, 1);
  }
  tzset();
  struct tm tm = {0};
  tm.tm_year = year - 1900;
  tm.tm_mon = month - 1;
  tm.tm_mday = day;
  tm.tm_hour = hour;
  tm.tm_min = minute;
  tm.tm_sec = second;
  tm.tm_isdst = -1;
  struct tm want = tm;
  time_t t = mktime(&tm);
  /* mktime normalises (30 February -> 2 March, 02:30 of a skipped hour -> 03:30): a time that
   * comes back different did not exist as written */
  if (t == (time_t)-1 || tm.tm_year != want.tm_year || tm.tm_mon != want.tm_mon || tm.tm_mday != want.tm_mday ||
      tm.tm_hour != want.tm_hour || tm.tm_min != want.tm_min || tm.tm_sec != want.tm_sec)
    rc = TP_EINVAL;
  else {
    /* a repeated hour: mktime may pick either pass; the first one is an hour earlier */
    struct tm e = want;
    e.tm_isdst = 1;
    time_t t1 = mktime(&e);
    if (t1 != (time_t)-1 && t1 < t && e.tm_hour == want.tm_hour && e.tm_min == want.tm_min) t = t1;
    *out = (double)t;
  }
  if (switch_tz) {
    if (had_old) setenv("TZ", old, 1);
    else unsetenv("TZ");
    tzset();
  }
  pthread_mutex_unlock(&tz_mu);
  return rc;
}

uint64_t peak_call_key(const char *series_uid, const char *requester)
{
  uint64_t h = 1469598103934665603ull;   /* FNV-1a 64 */
  for (const char *p = series_uid; p && *p; p++) h = (h ^ (unsigned char)*p) * 1099511628211ull;
  h = (h ^ 0xff) * 1099511628211ull;     /* separator: ("ab","c") != ("a","bc") */
  for (const char *p = requester; p && *p; p++) h = (h ^ (unsigned char)*p) * 1099511628211ull;
  return h ? h : 1;                      /* 0 marks an empty slot */
}

static void update_avg(struct peak_model *m)
{
  double s = 0;
  for (int b = 0; b < PEAK_BINS; b++) s += peak_mean(m, PEAK_WEEKDAY, b);
  m->weekday_avg = s / PEAK_BINS;
}

int peak_new(const struct peak_cfg *c, const double (*prior)[PEAK_BINS], struct peak_model **out)
{
  *out = NULL;
  if (c->prior_weight <= 0 || c->half_life_days <= 0 || c->daily_calls < 0 || c->z < 0 ||
      c->nholidays < 0 || c->nholidays > PEAK_HOLIDAYS_MAX)
    return TP_EINVAL;
  struct peak_model *m = calloc(1, sizeof *m);
  if (!m) return TP_ENOMEM;
  m->cfg = *c;
  m->cur_tab = m->tab;
  m->prev = m->tab + PEAK_DEDUP_SLOTS / 2;
  m->gen_start = -1e18;
  if (prior) memcpy(m->prior, prior, sizeof m->prior);
  else peak_prior_default(c->daily_calls, m->prior);
  update_avg(m);
  *out = m;
  return 0;
}

void peak_free(struct peak_model *m) { free(m); }

/* Folds the current day (its counts, its steps' exposure) into the sums at time t. */
static void fold(struct peak_model *m, double t)
{
  double w = m->ref > 0 ? exp2(-(t - m->ref) / (m->cfg.half_life_days * 86400.0)) : 1.0;
  if (w > 1) w = 1;
  for (int ty = 0; ty < PEAK_NTYPES; ty++)
    for (int b = 0; b < PEAK_BINS; b++) {
      m->S[ty][b] *= w;
      m->Q[ty][b] *= w;
      m->E[ty][b] *= w;
    }
  double e[PEAK_BINS] = {0};
  for (int i = 0; i < m->day.nsteps; i++) e[m->day.bin[i]] += 1;
  int ty = m->day.type;
  for (int b = 0; b < PEAK_BINS; b++) {
    if (e[b] <= 0) continue;   /* a skipped hour: no evidence either way */
    m->S[ty][b] += m->cur[b];
    m->Q[ty][b] += m->cur[b] * m->cur[b] / e[b];
    m->E[ty][b] += e[b];
  }
  m->ref = t;
  memset(m->cur, 0, sizeof m->cur);
  update_avg(m);
}

/* Moves the counted day forward to the one containing t, folding each day that ended. */
static int advance(struct peak_model *m, double t)
{
  if (!m->have_day) {
    int rc = peak_day_of(&m->cfg, t, &m->day);
    if (rc) return rc;
    m->have_day = 1;
    return 0;
  }
  while (t >= m->day.end) {
    fold(m, m->day.end);
    struct peak_day next;
    int rc = peak_day_of(&m->cfg, m->day.end + 1, &next);
    if (rc) return rc;
    m->day = next;
  }
  return 0;
}

/* Looks key up in one generation's table; its slot (the key's or the empty one that ends the
 * probe), or NULL if the table is full. */
static struct dedup *probe(struct dedup *tab, uint64_t key)
{
  size_t mask = PEAK_DEDUP_SLOTS / 2 - 1, i = (size_t)(key * 0x9E3779B97F4A7C15ull >> 40) & mask;
  for (size_t k = 0; k <= mask; k++, i = (i + 1) & mask)
    if (tab[i].key == key || tab[i].key == 0) return &tab[i];
  return NULL;
}

/* 1 if the call is new (counted), 0 if (series, requester) was counted within PEAK_DEDUP_S. */
static int dedupe(struct peak_model *m, const struct peak_call *c)
{
  if (c->at - m->gen_start >= PEAK_DEDUP_S) {   /* a new generation: the older one is dropped */
    struct dedup *t = m->prev;
    m->prev = m->cur_tab;
    m->cur_tab = t;
    memset(m->cur_tab, 0, PEAK_DEDUP_SLOTS / 2 * sizeof *t);
    m->gen_start = c->at;
  }
  struct dedup *d = probe(m->prev, c->key);
  if (d && d->key == c->key && c->at - d->at < PEAK_DEDUP_S) return 0;
  d = probe(m->cur_tab, c->key);
  if (d && d->key == c->key && c->at - d->at < PEAK_DEDUP_S) return 0;
  if (d) {   /* a full table (more than 8192 keys in 10 minutes) counts the call: it can only overcount */
    d->key = c->key;
    d->at = c->at;
  }
  return 1;
}

int peak_observe(struct peak_model *m, const struct peak_call *v, size_t n, double until)
{
  int rc;
  for (size_t i = 0; i < n; i++) {
    if (v[i].at < m->until) continue;
    if ((rc = advance(m, v[i].at))) return rc;
    m->seen++;
    if (!dedupe(m, &v[i])) continue;
    m->counted++;
    long k = (long)floor((v[i].at - m->day.start) / PEAK_BIN_S);
    if (k < 0) k = 0;
    if (k >= m->day.nsteps) k = m->day.nsteps - 1;
    m->cur[m->day.bin[k]] += 1;
    m->until = v[i].at;
  }
  if (m->have_day && (rc = advance(m, until))) return rc;
  if (until > m->until) m->until = until;
  return 0;
}

void peak_stats(const struct peak_model *m, long *seen, long *counted, double *until)
{
  if (seen) *seen = m->seen;
  if (counted) *counted = m->counted;
  if (until) *until = m->until;
}

double peak_prior(const struct peak_model *m, int type, int bin) { return m->prior[type][bin]; }

double peak_mean(const struct peak_model *m, int type, int bin)
{
  double b0 = m->cfg.prior_weight, a0 = b0 * m->prior[type][bin];
  return (a0 + m->S[type][bin]) / (b0 + m->E[type][bin]);
}

double peak_upper(const struct peak_model *m, int type, int bin)
{
  double mean = peak_mean(m, type, bin), E = m->E[type][bin], D = 1.0;
  if (E >= 2.0 && m->S[type][bin] > 0) {
    double mu = m->S[type][bin] / E, var = m->Q[type][bin] / E - mu * mu;
    if (var / mu > 1.0) D = var / mu;
  }
  double var = D * mean + mean / (m->cfg.prior_weight + E);
  return mean + m->cfg.z * sqrt(var);
}

int peak_today(const struct peak_model *m, double out[PEAK_BINS], struct peak_day *day)
{
  memcpy(out, m->cur, sizeof m->cur);
  if (!m->have_day) {
    memset(out, 0, sizeof m->cur);
    return 0;
  }
  if (day) *day = m->day;
  return 1;
}

int peak_is_peak(const struct peak_model *m, int type, int bin)
{
  return m->weekday_avg > 0 && peak_mean(m, type, bin) >= PEAK_FACTOR * m->weekday_avg;
}

int peak_forecast(const struct peak_model *m, double t, int nsteps, double *step0, double *mean, double *upper,
                  unsigned char *is_peak)
{
  struct peak_day d;
  int rc = peak_day_of(&m->cfg, t, &d);
  if (rc) return rc;
  long k = (long)floor((t - d.start) / PEAK_BIN_S);
  if (k < 0) k = 0;
  if (k >= d.nsteps) k = d.nsteps - 1;
  if (step0) *step0 = d.start + k * PEAK_BIN_S;
  for (int i = 0; i < nsteps; i++) {
    if (k >= d.nsteps) {
      double next = d.end;
      if ((rc = peak_day_of(&m->cfg, next + 1, &d))) return rc;
      k = 0;
    }
    int b = d.bin[k];
    if (mean) mean[i] = peak_mean(m, d.type, b);
    if (upper) upper[i] = peak_upper(m, d.type, b);
    if (is_peak) is_peak[i] = (unsigned char)peak_is_peak(m, d.type, b);
    k++;
  }
  return 0;
}
