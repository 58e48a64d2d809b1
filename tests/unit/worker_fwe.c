/* Unit tests of worker/seg/fwe.c and its use by thr.c: the tabulated search against a brute-force
 * exhaustive search of each criterion (memberships evaluated from their definition for every
 * triple) on small histograms; three (and two) well-separated classes with the thresholds between
 * them; a noisy three-class volume segmented by --method fwe's stage; the refused inputs. */
#include <float.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "fwe.h"
#include "thr.h"
#include "tp_err.h"
#include "tp_test_vol.h"
#include "vol.h"

/* the definitions of fwe.h, written out again: Zadeh's S rising from lo to hi */
static double S(int k, int lo, int hi)
{
  if (k <= lo) return 0;
  if (k >= hi) return 1;
  double t = (double)(k - lo) / (hi - lo);
  return t <= 0.5 ? 2 * t * t : 1 - 2 * (1 - t) * (1 - t);
}

/* the criterion of (a, b, c) on the normalised histogram h, straight from the memberships;
 * -DBL_MAX when a class is empty */
static double brute_score(const double *h, int L, enum fwe_crit crit, int nc, int a, int b, int c)
{
  double tot = 0;
  for (int j = 0; j < nc; j++) {
    double P = 0, mu[64];
    for (int k = 0; k < L; k++) {
      double d = nc == 3 ? 1 - S(k, a, b) : 1 - S(k, a, c), br = nc == 3 ? S(k, b, c) : S(k, a, c);
      mu[k] = nc == 3 ? (j == 0 ? d : j == 2 ? br : 1 - d - br) : (j == 0 ? d : br);
      P += h[k] * mu[k];
    }
    if (!(P > 0)) return -DBL_MAX;
    if (crit == FWE_CHENG) {
      tot += -P * log(P);
      continue;
    }
    for (int k = 0; k < L; k++) {
      double r = h[k] * mu[k] / P;
      if (r > 0) tot -= (crit == FWE_WEIGHTED ? mu[k] : 1.0) * r * log(r);
    }
  }
  return tot;
}

static void brute_find(const double *p, int L, enum fwe_crit crit, int nc, int abc[3], double *score)
{
  double h[64], s = 0, best = -DBL_MAX;
  for (int k = 0; k < L; k++) s += p[k];
  for (int k = 0; k < L; k++) h[k] = p[k] / s;
  abc[0] = abc[1] = abc[2] = -1;
  if (nc == 2)
    for (int a = 0; a < L; a++)
      for (int c = a + 1; c < L; c++) {
        double v = brute_score(h, L, crit, 2, a, -1, c);
        if (v > best) best = v, abc[0] = a, abc[1] = (a + c) / 2, abc[2] = c;
      }
  else
    for (int a = 0; a < L; a++)
      for (int b = a + 1; b < L; b++)
        for (int c = b + 1; c < L; c++) {
          double v = brute_score(h, L, crit, 3, a, b, c);
          if (v > best) best = v, abc[0] = a, abc[1] = b, abc[2] = c;
        }
  *score = best;
}

static void exhaustive(void **st)
{
  (void)st;
  const enum fwe_crit crits[3] = {FWE_WEIGHTED, FWE_UNWEIGHTED, FWE_CHENG};
  uint64_t rs = 7;
  for (int trial = 0; trial < 4; trial++) {
    /* 24 bins: three bumps at random places and heights on a random floor (some bins empty) */
    const int L = 24;
    double p[24];
    for (int k = 0; k < L; k++) {
      double u = tp_test_nrand(&rs);
      p[k] = k % 5 == 3 && trial % 2 ? 0 : fabs(u) * 0.2;
    }
    for (int j = 0; j < 3; j++) {
      double m = 3 + 7 * j + 2 * fabs(tp_test_nrand(&rs)), w = 1 + fabs(tp_test_nrand(&rs));
      for (int k = 0; k < L; k++) p[k] += w * exp(-(k - m) * (k - m) / 4);
    }
    for (int ci = 0; ci < 3; ci++)
      for (int nc = 2; nc <= 3; nc++) {
        struct fwe_result r;
        int abc[3];
        double best;
        assert_int_equal(fwe_find(p, L, crits[ci], nc, &r), 0);
        brute_find(p, L, crits[ci], nc, abc, &best);
        assert_true(fabs(r.score - best) < 1e-9 * (1 + fabs(best)));
        assert_int_equal(r.a, abc[0]);
        assert_int_equal(r.b, abc[1]);
        assert_int_equal(r.c, abc[2]);
        if (nc == 3) {
          assert_true(fabs(r.t1 - (r.a + r.b) / 2.0) < 1e-12 && fabs(r.t2 - (r.b + r.c) / 2.0) < 1e-12);
          /* the thresholds are where dark and bright cross 0.5 */
          if (r.t1 == floor(r.t1)) assert_true(fabs(1 - S((int)r.t1, r.a, r.b) - 0.5) < 1e-12);
          if (r.t2 == floor(r.t2)) assert_true(fabs(S((int)r.t2, r.b, r.c) - 0.5) < 1e-12);
        }
      }
  }
}

static void separated(void **st)
{
  (void)st;
  /* three equal, disjoint classes in 64 bins: fwe and Cheng put T1 and T2 in the gaps; the
   * unweighted entropy (fwe.h's FWE_UNWEIGHTED) spreads its fuzzy band wider than fwe's: weighting
   * each grey level by its membership is what keeps the band on the gaps */
  double p[64] = {0};
  for (int k = 5; k < 15; k++) p[k] = 1;
  for (int k = 28; k < 38; k++) p[k] = 1;
  for (int k = 50; k < 60; k++) p[k] = 1;
  const enum fwe_crit crits[3] = {FWE_WEIGHTED, FWE_CHENG, FWE_UNWEIGHTED};
  struct fwe_result r[3];
  for (int ci = 0; ci < 3; ci++) {
    assert_int_equal(fwe_find(p, 64, crits[ci], 3, &r[ci]), 0);
    print_message("crit %d: a %d b %d c %d T1 %.1f T2 %.1f\n", crits[ci], r[ci].a, r[ci].b, r[ci].c, r[ci].t1,
                  r[ci].t2);
  }
  for (int ci = 0; ci < 2; ci++) assert_true(r[ci].t1 > 14 && r[ci].t1 < 28 && r[ci].t2 > 37 && r[ci].t2 < 50);
  assert_true(r[2].c - r[2].a > r[0].c - r[0].a);
  /* two classes */
  double q[64] = {0};
  for (int k = 6; k < 20; k++) q[k] = 2;
  for (int k = 40; k < 54; k++) q[k] = 1.5; /* as wide as the first: an entropy splits a wider box */
  for (int ci = 0; ci < 2; ci++) {
    struct fwe_result r2;
    assert_int_equal(fwe_find(q, 64, crits[ci], 2, &r2), 0);
    print_message("2 classes crit %d: a %d c %d T %.1f\n", crits[ci], r2.a, r2.c, r2.t1);
    assert_true(r2.t1 > 19 && r2.t1 < 40 && r2.t2 == r2.t1);
  }
}

static void volume(void **st)
{
  (void)st;
  struct volume v;
  struct mask t, o, o2;
  tp_test_three_class(&v, &t); /* means 50, 120, 180, sd 6 */
  double th[2], abc[3], th2[2], abc2[3];
  const enum thr_method ms[2] = {THR_FWE, THR_CHENG};
  for (int mi = 0; mi < 2; mi++) {
    assert_int_equal(thr_segment(&v, NULL, ms[mi], 3, &o, th, abc), 0);
    print_message("%s: a %.1f b %.1f c %.1f T1 %.1f T2 %.1f\n", mi ? "cheng" : "fwe", abc[0], abc[1], abc[2],
                  th[0], th[1]);
    assert_true(abc[0] < abc[1] && abc[1] < abc[2]);
    assert_true(fabs(th[0] - (abc[0] + abc[1]) / 2) < 1e-9 && fabs(th[1] - (abc[1] + abc[2]) / 2) < 1e-9);
    size_t N = vol_nvox3(v.dim), wrong = 0;
    for (size_t i = 0; i < N; i++) wrong += o.data[i] != t.data[i];
    if (ms[mi] == THR_FWE) { /* the classes are 70 apart, 6 sd: fwe's cuts fall between them */
      assert_true(th[0] > 68 && th[0] < 102 && th[1] > 138 && th[1] < 162);
      assert_true(wrong < N / 200);
    }
    /* deterministic: the same thresholds, the same labels */
    assert_int_equal(thr_segment(&v, NULL, ms[mi], 3, &o2, th2, abc2), 0);
    assert_true(th2[0] == th[0] && th2[1] == th[1] && abc2[0] == abc[0] && abc2[2] == abc[2]);
    assert_memory_equal(o.data, o2.data, N);
    mask_free(&o);
    mask_free(&o2);
  }
  /* otsu and kapur leave abc at 0 */
  abc[0] = abc[1] = abc[2] = 5;
  assert_int_equal(thr_find(&v, NULL, THR_KAPUR, 3, th, abc), 0);
  assert_true(abc[0] == 0 && abc[1] == 0 && abc[2] == 0);
  /* two classes (the generic profile's start): t[1] is DBL_MAX */
  assert_int_equal(thr_find(&v, NULL, THR_FWE, 2, th, abc), 0);
  assert_true(th[1] == DBL_MAX && th[0] > 50 && th[0] < 180);
  mask_free(&t);
  vol_free(&v);
}

static void refused(void **st)
{
  (void)st;
  double p[8] = {1, 2, 3, 4, 4, 3, 2, 1}, z[8] = {0};
  struct fwe_result r;
  assert_int_equal(fwe_find(p, 8, FWE_WEIGHTED, 4, &r), TP_EINVAL);
  assert_int_equal(fwe_find(p, 2, FWE_WEIGHTED, 3, &r), TP_EINVAL);
  assert_int_equal(fwe_find(z, 8, FWE_CHENG, 3, &r), TP_EEMPTY);
  p[3] = -1;
  assert_int_equal(fwe_find(p, 8, FWE_WEIGHTED, 3, &r), TP_EINVAL);
  p[3] = NAN;
  assert_int_equal(fwe_find(p, 8, FWE_WEIGHTED, 3, &r), TP_EINVAL);
  /* all the mass in one bin: no triple gives every class mass */
  double one[8] = {0, 0, 0, 5, 0, 0, 0, 0};
  assert_int_equal(fwe_find(one, 8, FWE_WEIGHTED, 3, &r), TP_EEMPTY);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(exhaustive),
    cmocka_unit_test(separated),
    cmocka_unit_test(volume),
    cmocka_unit_test(refused),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
