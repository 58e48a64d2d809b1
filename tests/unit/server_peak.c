/* Unit tests for server/peak.c: the daily call-peak model. No data gives the prior; a synthetic
 * Poisson log from a known profile is learned within 10 % per bin after 8 simulated weeks; the
 * daylight-saving days' 92 and 100 steps; holidays counted as Sundays; the 10-minute dedupe. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "clock.h"
#include "peak.h"
#include "tp_err.h"

static double at(const char *iso)
{
  double t;
  assert_int_equal(clk_parse_start(iso, &t), 0);
  return t;
}

static void no_data_is_prior(void **state)
{
  (void)state;
  struct peak_cfg c;
  peak_cfg_defaults(&c);
  strcpy(c.tz, "Europe/Berlin");
  struct peak_model *m;
  assert_int_equal(peak_new(&c, NULL, &m), 0);
  double day = 0, work = 0, h10 = 0, h12 = 0, h11 = 0, night = 0;
  for (int b = 0; b < PEAK_BINS; b++) {
    for (int t = 0; t < PEAK_NTYPES; t++) assert_true(fabs(peak_mean(m, t, b) - peak_prior(m, t, b)) < 1e-12);
    double v = peak_mean(m, PEAK_WEEKDAY, b);
    day += v;
    if (b >= 32 && b < 68) work += v;
    if (b / 4 == 10) h10 += v;
    if (b / 4 == 11) h11 += v;
    if (b / 4 == 12) h12 += v;
    if (b / 4 == 3) night += v;
    assert_true(peak_upper(m, PEAK_WEEKDAY, b) > v);
  }
  assert_true(fabs(day - 400) < 1e-9);
  assert_true(fabs(work / day - 0.77) < 1e-9);
  assert_true(fabs(h10 / day - 0.101) < 1e-9);
  assert_true(h12 < h11);                       /* the noon dip */
  assert_true(night / day < 0.011);
  for (int b = 0; b < PEAK_BINS; b++) {         /* the busiest hour is 10-11 h */
    int h = b / 4;
    assert_true(peak_mean(m, PEAK_WEEKDAY, b) <= peak_mean(m, PEAK_WEEKDAY, 40) + 1e-12 || h == 10);
  }
  assert_true(peak_is_peak(m, PEAK_WEEKDAY, 40));
  assert_false(peak_is_peak(m, PEAK_WEEKDAY, 8));
  assert_false(peak_is_peak(m, PEAK_SUNDAY, 40));
  double today[PEAK_BINS];
  assert_int_equal(peak_today(m, today, NULL), 0);
  peak_free(m);
}

/* xorshift64*: the test's own deterministic generator */
static uint64_t rng = 88172645463325252ull;
static double urand(void)
{
  rng ^= rng >> 12; rng ^= rng << 25; rng ^= rng >> 27;
  return (double)((rng * 2685821657736338717ull) >> 11) / 9007199254740992.0;
}

/* The known profile, different from the prior the model starts from: the weekday's shape moved
 * an hour later and 1.25x its volume; Saturday 0.8x and Sunday 1.5x the prior's. (The pull of the
 * prior is prior_weight / (prior_weight + E): with E about 4.7 decayed days for a weekend type
 * after 8 weeks, a weekend shape far from the prior could not be learned within 10 % yet.) */
static double truth[PEAK_NTYPES][PEAK_BINS];
static void make_truth(double daily)
{
  double p[PEAK_NTYPES][PEAK_BINS];
  peak_prior_default(daily, p);
  static const double f[PEAK_NTYPES] = {1.25, 0.8, 1.5};
  for (int t = 0; t < PEAK_NTYPES; t++)
    for (int b = 0; b < PEAK_BINS; b++) truth[t][b] = f[t] * p[t][t == PEAK_WEEKDAY ? (b + PEAK_BINS - 4) % PEAK_BINS : b];
}

/* A Poisson process with the profile's rate over one local day: calls with fresh keys. */
static size_t day_calls(const struct peak_day *d, struct peak_call *v, size_t cap)
{
  size_t n = 0;
  for (int i = 0; i < d->nsteps; i++) {
    double lam = truth[d->type][d->bin[i]] / PEAK_BIN_S, t0 = d->start + i * PEAK_BIN_S, t = t0;
    for (;;) {
      t += -log(1 - urand()) / lam;
      if (t >= t0 + PEAK_BIN_S) break;
      assert_true(n < cap);
      v[n].at = t;
      v[n].key = (uint64_t)(urand() * 9e15) + 1;
      n++;
    }
  }
  return n;
}

static void learns_known_profile(void **state)
{
  (void)state;
  struct peak_cfg c;
  peak_cfg_defaults(&c);
  strcpy(c.tz, "Europe/Berlin");
  c.daily_calls = 200000;     /* the prior's scale */
  c.prior_weight = 0.5;
  make_truth(200000);         /* >= 270 calls per bin and day: the counts' noise is small */
  struct peak_model *m;
  assert_int_equal(peak_new(&c, NULL, &m), 0);
  size_t cap = 600000;
  struct peak_call *v = malloc(cap * sizeof *v);
  assert_non_null(v);
  double t = at("2026-01-05T00:00:00+01:00");   /* a Monday, local midnight */
  long total = 0;
  for (int day = 0; day < 56; day++) {
    struct peak_day d;
    assert_int_equal(peak_day_of(&c, t + 1, &d), 0);
    size_t n = day_calls(&d, v, cap);
    assert_int_equal(peak_observe(m, v, n, d.end), 0);
    total += (long)n;
    t = d.end;
  }
  long seen, counted;
  peak_stats(m, &seen, &counted, NULL);
  assert_int_equal(seen, total);
  assert_int_equal(counted, total);   /* every key fresh: nothing deduped */
  double worst = 0;
  for (int ty = 0; ty < PEAK_NTYPES; ty++)
    for (int b = 0; b < PEAK_BINS; b++) {
      double e = fabs(peak_mean(m, ty, b) / truth[ty][b] - 1);
      if (e > worst) worst = e;
      if (e >= 0.10) print_message("type %d bin %d mean %.2f truth %.2f E-check\n", ty, b, peak_mean(m, ty, b), truth[ty][b]);
      assert_true(e < 0.10);
      assert_true(peak_upper(m, ty, b) > peak_mean(m, ty, b));
    }
  print_message("learned %ld calls in 8 weeks: worst bin error %.1f %%\n", total, worst * 100);
  /* the peak moved an hour later with the truth: 11-12 h is now the busiest weekday hour */
  assert_true(peak_mean(m, PEAK_WEEKDAY, 44) > peak_mean(m, PEAK_WEEKDAY, 40));
  free(v);
  peak_free(m);
}

static void daylight_saving_days(void **state)
{
  (void)state;
  struct peak_cfg c;
  peak_cfg_defaults(&c);
  strcpy(c.tz, "Europe/Berlin");
  struct peak_day d;
  assert_int_equal(peak_day_of(&c, at("2026-03-29T12:00:00Z"), &d), 0);  /* 23 h: 2:00 -> 3:00 */
  assert_int_equal(d.nsteps, 92);
  assert_int_equal(d.type, PEAK_SUNDAY);
  assert_true(d.end - d.start == 23 * 3600.0);
  int seen[PEAK_BINS] = {0};
  for (int i = 0; i < d.nsteps; i++) seen[d.bin[i]]++;
  for (int b = 0; b < PEAK_BINS; b++) assert_int_equal(seen[b], b >= 8 && b < 12 ? 0 : 1);

  assert_int_equal(peak_day_of(&c, at("2026-10-25T12:00:00Z"), &d), 0);  /* 25 h: 3:00 -> 2:00 */
  assert_int_equal(d.nsteps, 100);
  memset(seen, 0, sizeof seen);
  for (int i = 0; i < d.nsteps; i++) seen[d.bin[i]]++;
  for (int b = 0; b < PEAK_BINS; b++) assert_int_equal(seen[b], b >= 8 && b < 12 ? 2 : 1);

  /* one call in every real step of the 25-hour day: per real 15 minutes the rate is 1 in every
   * bin, the repeated hour's included (its 2 calls over an exposure of 2) */
  struct peak_model *m;
  c.prior_weight = 1;
  assert_int_equal(peak_new(&c, NULL, &m), 0);
  struct peak_call v[100];
  for (int i = 0; i < d.nsteps; i++) { v[i].at = d.start + i * 900 + 10; v[i].key = (uint64_t)i + 1; }
  assert_int_equal(peak_observe(m, v, (size_t)d.nsteps, d.end), 0);
  for (int b = 0; b < PEAK_BINS; b++) {
    double p = peak_prior(m, PEAK_SUNDAY, b), e = b >= 8 && b < 12 ? 2 : 1;
    assert_true(fabs(peak_mean(m, PEAK_SUNDAY, b) - (p + e) / (1 + e)) < 1e-9);
    assert_true(fabs(peak_mean(m, PEAK_WEEKDAY, b) - peak_prior(m, PEAK_WEEKDAY, b)) < 1e-12);
  }
  peak_free(m);

  /* the 23-hour day: the skipped hour keeps its prior (no exposure), the others learn */
  assert_int_equal(peak_new(&c, NULL, &m), 0);
  assert_int_equal(peak_day_of(&c, at("2026-03-29T12:00:00Z"), &d), 0);
  for (int i = 0; i < d.nsteps; i++) { v[i].at = d.start + i * 900 + 10; v[i].key = (uint64_t)i + 1; }
  assert_int_equal(peak_observe(m, v, (size_t)d.nsteps, d.end), 0);
  for (int b = 0; b < PEAK_BINS; b++) {
    double p = peak_prior(m, PEAK_SUNDAY, b);
    double want = b >= 8 && b < 12 ? p : (p + 1) / 2;
    assert_true(fabs(peak_mean(m, PEAK_SUNDAY, b) - want) < 1e-9);
  }
  peak_free(m);
}

static void holidays_are_sundays(void **state)
{
  (void)state;
  struct peak_cfg c;
  peak_cfg_defaults(&c);
  strcpy(c.tz, "America/New_York");
  c.holidays[c.nholidays++] = 20261225;
  struct peak_day d;
  assert_int_equal(peak_day_of(&c, at("2026-12-24T12:00:00-05:00"), &d), 0);
  assert_int_equal(d.type, PEAK_WEEKDAY);
  assert_int_equal(d.ymd, 20261224);
  assert_int_equal(peak_day_of(&c, at("2026-12-25T12:00:00-05:00"), &d), 0);
  assert_int_equal(d.type, PEAK_SUNDAY);                    /* a Friday, but a holiday */
  assert_true(d.start == at("2026-12-25T00:00:00-05:00"));  /* local midnight, not UTC's */
  assert_int_equal(peak_day_of(&c, at("2026-12-26T04:59:00Z"), &d), 0);
  assert_int_equal(d.ymd, 20261225);                        /* still the 25th in New York */
  assert_int_equal(peak_day_of(&c, at("2026-12-26T12:00:00-05:00"), &d), 0);
  assert_int_equal(d.type, PEAK_SATURDAY);

  /* a holiday's calls teach the Sunday bins, not the weekday's */
  struct peak_model *m;
  assert_int_equal(peak_new(&c, NULL, &m), 0);
  assert_int_equal(peak_day_of(&c, at("2026-12-25T12:00:00-05:00"), &d), 0);
  struct peak_call v[40];
  for (int i = 0; i < 40; i++) { v[i].at = d.start + 10 * 3600 + i * 20; v[i].key = (uint64_t)i + 1; }
  assert_int_equal(peak_observe(m, v, 40, d.end), 0);
  assert_true(peak_mean(m, PEAK_SUNDAY, 40) > peak_prior(m, PEAK_SUNDAY, 40) * 2);
  assert_true(fabs(peak_mean(m, PEAK_WEEKDAY, 40) - peak_prior(m, PEAK_WEEKDAY, 40)) < 1e-12);
  assert_true(fabs(peak_mean(m, PEAK_SATURDAY, 40) - peak_prior(m, PEAK_SATURDAY, 40)) < 1e-12);
  peak_free(m);
}

static void dedupe_ten_minutes(void **state)
{
  (void)state;
  struct peak_cfg c;
  peak_cfg_defaults(&c);
  strcpy(c.tz, "UTC");
  struct peak_model *m;
  assert_int_equal(peak_new(&c, NULL, &m), 0);
  double t0 = at("2026-12-21T10:00:00Z");
  uint64_t a = peak_call_key("1.2.3", "10.0.0.1"), b = peak_call_key("1.2.3", "10.0.0.2");
  uint64_t x = peak_call_key("1.2.3", "10.0.0.1");
  assert_true(a == x && a != b);
  assert_true(peak_call_key("1.2", "3") != peak_call_key("1.", "23"));
  struct peak_call v[] = {
    {t0, a}, {t0 + 60, a}, {t0 + 120, b}, {t0 + 599, a},   /* a counted once, b once */
    {t0 + 601, a},                                         /* 10 minutes after a's count: again */
    {t0 + 900, b}, {t0 + 3000, a},
  };
  assert_int_equal(peak_observe(m, v, 7, t0 + 3600), 0);
  long seen, counted;
  peak_stats(m, &seen, &counted, NULL);
  assert_int_equal(seen, 7);
  assert_int_equal(counted, 5);
  double today[PEAK_BINS];
  struct peak_day d;
  assert_int_equal(peak_today(m, today, &d), 1);
  assert_int_equal(d.ymd, 20261221);
  assert_true(today[40] == 3 && today[41] == 1 && today[43] == 1);
  /* rows seen again (the next read overlaps the last) are skipped */
  assert_int_equal(peak_observe(m, v, 7, t0 + 3600), 0);
  peak_stats(m, &seen, &counted, NULL);
  assert_int_equal(seen, 7);
  peak_free(m);
}

static void forecast_steps(void **state)
{
  (void)state;
  struct peak_cfg c;
  peak_cfg_defaults(&c);
  strcpy(c.tz, "Europe/Berlin");
  struct peak_model *m;
  assert_int_equal(peak_new(&c, NULL, &m), 0);
  double step0, mean[192], upper[192];
  unsigned char pk[192];
  double t = at("2026-12-21T07:50:00+01:00");   /* Monday */
  assert_int_equal(peak_forecast(m, t, 192, &step0, mean, upper, pk), 0);
  assert_true(step0 == at("2026-12-21T07:45:00+01:00"));
  assert_false(pk[0]);
  assert_true(pk[1]);                                 /* 8:00 */
  assert_true(fabs(mean[9] - peak_mean(m, PEAK_WEEKDAY, 40)) < 1e-12);   /* 10:00 */
  assert_false(pk[1 + 36]);                           /* 17:00 */
  assert_true(pk[1 + 96]);                            /* Tuesday 8:00 */
  peak_free(m);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(no_data_is_prior),
    cmocka_unit_test(learns_known_profile),
    cmocka_unit_test(daylight_saving_days),
    cmocka_unit_test(holidays_are_sundays),
    cmocka_unit_test(dedupe_ten_minutes),
    cmocka_unit_test(forecast_steps),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
