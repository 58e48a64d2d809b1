/* peak: the daily call-peak model the prefetch scheduler plans with (docs/scheduler.md).
 *
 * A call is one result fetch (mask or mesh) of a series by a requester, counted once per
 * PEAK_DEDUP_S (10 minutes): a viewer that fetches the mask, then the mesh, then the mask again
 * is one call. Calls are binned by local wall-clock time in the hospital's time zone (IANA name,
 * "" = the system's) into 96 bins of 15 minutes, for three day types: weekday, Saturday, and
 * Sunday or holiday (a configured list of local dates).
 *
 * Daylight saving: a day is the span from one local midnight to the next, walked in real
 * 15-minute steps; each step counts for the wall-clock bin it starts in. A 23-hour day has
 * 92 steps: the 4 bins of the skipped hour get no exposure that day (neither a count nor a zero).
 * A 25-hour day has 100 steps: the 4 bins of the repeated hour get exposure 2 and the calls of
 * both passes. So a bin's rate is always calls per real 15 minutes.
 *
 * Rate per (day type, bin): the Gamma-Poisson posterior mean. Prior Gamma(a0, b0) with
 * b0 = prior_weight (days of evidence the prior is worth) and a0 = prior_weight * prior_rate;
 * observed calls S and exposure E (in days) decayed by 2^(-age / half_life):
 *     mean  = (a0 + S) / (b0 + E)
 * The upper value is the normal approximation of the predictive upper quantile of one day's
 * count in the bin, from the mean and the counts' variance-to-mean ratio D:
 *     D     = max(1, weighted variance of the per-exposure counts / their weighted mean)
 *             (D = 1, Poisson, while E < 2 days)
 *     var   = D * mean + mean / (b0 + E)        (count noise + the rate's own uncertainty)
 *     upper = mean + z * sqrt(var)              (z = 1.645: the 95 % quantile)
 * A day is folded into the sums when it ends (the next call or observe time after its last
 * local midnight); the current day's counts are shown (peak_today) but not yet learned.
 *
 * Pure C over plain structs: no I/O, no clock. The one global it touches is the C library's
 * time zone (TZ, tzset, localtime_r, mktime), taken under a mutex of this module for the few
 * conversions a day needs (peak_day_of), and left alone when TZ already names the zone (tetrapacsd
 * sets it once at start-up, before any thread: no setenv while threads run); nothing else in
 * tetrapacs uses local time. */
#ifndef PEAK_H
#define PEAK_H

#include <stddef.h>
#include <stdint.h>

#define PEAK_BINS 96
#define PEAK_BIN_S 900.0
#define PEAK_DAY_STEPS_MAX 104      /* a 25-hour day has 100 steps */
#define PEAK_HOLIDAYS_MAX 64
#define PEAK_DEDUP_S 600.0          /* one call per (series, requester) per 10 minutes */
#define PEAK_DEDUP_SLOTS 16384      /* open-addressing table of recent (series, requester) keys */
#define PEAK_FACTOR 1.5             /* a bin is "peak" when its mean is >= 1.5x the weekday's average bin */

enum peak_daytype { PEAK_WEEKDAY = 0, PEAK_SATURDAY = 1, PEAK_SUNDAY = 2, PEAK_NTYPES = 3 };

struct peak_cfg {
  char tz[64];                      /* IANA time zone ("Europe/Berlin"); "" = the system's */
  int nholidays;
  int holidays[PEAK_HOLIDAYS_MAX];  /* local dates YYYYMMDD counted as Sundays */
  double prior_weight;              /* b0: days of evidence the prior is worth (2) */
  double half_life_days;            /* decay of the observed counts (28) */
  double daily_calls;               /* the prior's weekday total calls (peak_prior_default) */
  double z;                         /* normal score of the upper quantile (1.645) */
};

/* One local day: real 15-minute steps from local midnight to the next. */
struct peak_day {
  double start, end;                /* Unix s of the two local midnights */
  int ymd;                          /* local date YYYYMMDD */
  int type;                         /* enum peak_daytype (holidays are PEAK_SUNDAY) */
  int nsteps;                       /* 96, or 92 / 100 on daylight-saving days */
  unsigned char bin[PEAK_DAY_STEPS_MAX];  /* wall-clock bin of step i (start + i * 900 s) */
};

/* One call: its time and the key of (series, requester) (peak_call_key). */
struct peak_call {
  double at;
  uint64_t key;
};

struct peak_model;

/* Fills c with the defaults (system zone, no holidays, weight 2, half-life 28 d, 400 calls, z 1.645). */
void peak_cfg_defaults(struct peak_cfg *c);
/* The default prior: calls per bin for each day type, for daily_calls weekday calls (see
 * docs/scheduler.md: 77 % of a weekday's calls 8-17 h, the busiest hour 10-11 h with 10.1 %, a
 * noon dip, about 2 %/h in the evening and 1 %/h at night; Saturday 35 % and Sunday 25 % of a
 * weekday, flatter). An assumption until the site's own log replaces it. */
void peak_prior_default(double daily_calls, double out[PEAK_NTYPES][PEAK_BINS]);
/* The local day that contains t. 0, or TP_EINVAL if the zone's conversion fails. */
int peak_day_of(const struct peak_cfg *c, double t, struct peak_day *out);
/* The Unix time of a local wall-clock time (year, month 1-12, day, hour, minute, second) in the
 * zone tz (an IANA name; "" or NULL: the process's TZ, which tetrapacsd sets at start-up). 0, or
 * TP_EINVAL for a time that does not exist there (month 13, 30 February, 25:00, the hour a
 * daylight-saving spring skips). A repeated autumn hour is read as its first pass. */
int peak_local_time(const char *tz, int year, int month, int day, int hour, int minute, int second, double *out);
/* A hash of (series, requester), the dedupe key of a call. */
uint64_t peak_call_key(const char *series_uid, const char *requester);

/* A model with the default prior (peak_prior_default of c->daily_calls), or prior (calls per bin;
 * copied) if not NULL. *out is freed with peak_free. 0, TP_EINVAL (bad cfg) or TP_ENOMEM. */
int peak_new(const struct peak_cfg *c, const double (*prior)[PEAK_BINS], struct peak_model **out);
void peak_free(struct peak_model *m);   /* NULL is a no-op */
/* Learns calls v[0..n) (sorted by time; those before the last observe's until are skipped as
 * already seen), then moves the model to until (>= every v[i].at): the days that ended by
 * then are folded in. 0 or TP_EINVAL (zone). */
int peak_observe(struct peak_model *m, const struct peak_call *v, size_t n, double until);
/* Calls seen and counted (after the dedupe) so far, and the time observe reached. */
void peak_stats(const struct peak_model *m, long *seen, long *counted, double *until);
/* The model's mean and upper calls of (day type, bin). */
double peak_mean(const struct peak_model *m, int type, int bin);
double peak_upper(const struct peak_model *m, int type, int bin);
/* The prior's calls of (day type, bin). */
double peak_prior(const struct peak_model *m, int type, int bin);
/* The calls counted so far in the current (not yet folded) day by bin; its day in *day (NULL: not
 * wanted). 0 if no day has begun (nothing observed yet): out zeroed. */
int peak_today(const struct peak_model *m, double out[PEAK_BINS], struct peak_day *day);
/* 1 if (type, bin) is a peak bin: mean >= PEAK_FACTOR * the weekday's average bin mean. */
int peak_is_peak(const struct peak_model *m, int type, int bin);
/* The forecast from t on: nsteps real 15-minute steps, step 0 the one containing t (its start
 * in *step0, aligned to the local day's steps); per step the mean and upper calls and whether
 * it is a peak bin (any of the outputs may be NULL). 0 or TP_EINVAL. */
int peak_forecast(const struct peak_model *m, double t, int nsteps, double *step0, double *mean, double *upper,
                  unsigned char *is_peak);

#endif
