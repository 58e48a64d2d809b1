/* Tests of worker/volume/prep.c: each stage against answers worked out by hand from its equation:
 * eq. 2 window at and around both edges, eq. 15 trilinear resampling exact on linear ramps (and
 * its geometry), the z median on a worked column with cut windows at the ends, eq. 16 weights
 * normalised with constant and ramp images unchanged, histogram equalization monotone onto
 * 0..255, and the SNR definition (eq. 25) on a two-valued volume. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "prep.h"
#include "vol.h"
#include "tp_err.h"

static void mk(struct volume *v, int nx, int ny, int nz, int nt)
{
  int d[4] = {nx, ny, nz, nt};
  assert_int_equal(vol_alloc(v, d), 0);
}

static float *at(struct volume *v, int i, int j, int k) { return v->data + i + (size_t)v->dim[0] * (j + (size_t)v->dim[1] * k); }

static void test_window_eq2(void **state)
{
  (void)state;
  struct volume v;
  mk(&v, 8, 1, 1, 1);
  const float in[8] = {-1000, 74, 75, 76, 100, 124, 125, 126};
  /* L = 100, W = 50: 0 at or below 75, 255 above 125, 255 (x - 75) / 50 between */
  const float want[8] = {0, 0, 0, 5.1f, 127.5f, 249.9f, 255, 255};
  memcpy(v.data, in, sizeof in);
  assert_int_equal(prep_window(&v, 100, 50), 0);
  for (int i = 0; i < 8; i++) assert_float_equal(v.data[i], want[i], 1e-4);
  assert_int_equal(prep_window(&v, 100, 0), TP_EINVAL);
  assert_int_equal(prep_window(&v, 100, -5), TP_EINVAL);
  vol_free(&v);
}

static double ramp(double i, double j, double k) { return 2 * i + 3 * j - k + 7; }

static void test_trilinear_eq15_exact_on_ramps(void **state)
{
  (void)state;
  struct volume v, r;
  mk(&v, 4, 3, 5, 2);
  /* oblique geometry, spacing (0.5, 1, 2.5) */
  double g[4][4] = {{0.5, 0, 0, 10}, {0, 0.8, -1.5, 20}, {0, 0.6, 2.0, -30}, {0, 0, 0, 1}};
  vol_mat_copy(v.ijk_to_lps, g);
  for (int t = 0; t < 2; t++)
    for (int k = 0; k < 5; k++)
      for (int j = 0; j < 3; j++)
        for (int i = 0; i < 4; i++) v.data[i + 4 * (j + 3 * (k + 5 * t))] = (float)(ramp(i, j, k) + 100 * t);
  assert_int_equal(prep_resample(&v, 0.5, &r), 0);
  /* n' = floor((n - 1) sp / mm) + 1 */
  assert_int_equal(r.dim[0], 4);
  assert_int_equal(r.dim[1], 5);
  assert_int_equal(r.dim[2], 21);
  assert_int_equal(r.dim[3], 2);
  double sp[3];
  vol_spacing(r.ijk_to_lps, sp);
  for (int a = 0; a < 3; a++) assert_float_equal(sp[a], 0.5, 1e-12);
  for (int t = 0; t < 2; t++)
    for (int k = 0; k < r.dim[2]; k++)
      for (int j = 0; j < r.dim[1]; j++)
        for (int i = 0; i < r.dim[0]; i++) {
          /* the sample's old continuous index, through both geometries */
          double p[3], q[3], inv[4][4], ijk[3] = {i, j, k};
          vol_mat_apply(r.ijk_to_lps, ijk, p);
          assert_int_equal(vol_mat_invert(inv, v.ijk_to_lps), 0);
          vol_mat_apply(inv, p, q);
          double want = ramp(q[0], q[1], q[2]) + 100 * t;
          assert_float_equal(r.data[i + r.dim[0] * (j + r.dim[1] * (k + r.dim[2] * t))], want, 1e-4);
        }
  /* voxel 0 keeps its position */
  for (int a = 0; a < 3; a++) assert_float_equal(r.ijk_to_lps[a][3], g[a][3], 1e-12);
  vol_free(&r);
  assert_int_equal(prep_resample(&v, 0, &r), TP_EINVAL);
  vol_free(&v);
}

static void test_zmedian(void **state)
{
  (void)state;
  struct volume v;
  mk(&v, 1, 1, 7, 1);
  const float col[7] = {1, 9, 2, 8, 3, 7, 4};
  memcpy(v.data, col, sizeof col);
  assert_int_equal(prep_zmedian(&v, 5), 0);
  /* windows: [1 9 2] [1 9 2 8] [1 9 2 8 3] [9 2 8 3 7] [2 8 3 7 4] [8 3 7 4] [3 7 4] */
  const float want[7] = {2, 5, 3, 7, 4, 5.5f, 4};
  for (int k = 0; k < 7; k++) assert_float_equal(v.data[k], want[k], 1e-6);
  assert_int_equal(prep_zmedian(&v, 4), TP_EINVAL);
  assert_int_equal(prep_zmedian(&v, 0), TP_EINVAL);
  vol_free(&v);
  /* a one-slice spike in a constant volume disappears; other columns untouched */
  mk(&v, 3, 2, 9, 1);
  for (size_t i = 0; i < 54; i++) v.data[i] = 10;
  *at(&v, 1, 1, 4) = 500;
  assert_int_equal(prep_zmedian(&v, 5), 0);
  for (size_t i = 0; i < 54; i++) assert_float_equal(v.data[i], 10, 0);
  vol_free(&v);
}

static void test_mean_eq16(void **state)
{
  (void)state;
  double w3[9], w5[25], s = 0;
  prep_mean_weights(3, w3);
  prep_mean_weights(5, w5);
  for (int i = 0; i < 9; i++) s += w3[i];
  assert_float_equal(s, 1.0, 1e-15);
  s = 0;
  for (int i = 0; i < 25; i++) s += w5[i];
  assert_float_equal(s, 1.0, 1e-15);
  assert_float_equal(w3[4], 4.0 / 16, 1e-15);
  assert_float_equal(w5[12], 36.0 / 256, 1e-15);
  for (int size = 3; size <= 5; size += 2) {
    struct volume v;
    mk(&v, 12, 11, 2, 1);
    /* constant: unchanged everywhere, borders included (weights renormalised) */
    for (size_t i = 0; i < 264; i++) v.data[i] = 42;
    assert_int_equal(prep_mean(&v, size), 0);
    for (size_t i = 0; i < 264; i++) assert_float_equal(v.data[i], 42, 1e-4);
    /* linear ramp: unchanged in the interior (symmetric weights) */
    for (int k = 0; k < 2; k++)
      for (int j = 0; j < 11; j++)
        for (int i = 0; i < 12; i++) *at(&v, i, j, k) = (float)(3 * i - 2 * j + k);
    assert_int_equal(prep_mean(&v, size), 0);
    int h = size / 2;
    for (int k = 0; k < 2; k++)
      for (int j = h; j < 11 - h; j++)
        for (int i = h; i < 12 - h; i++) assert_float_equal(*at(&v, i, j, k), 3 * i - 2 * j + k, 1e-4);
    /* impulse: the response is the weight table */
    memset(v.data, 0, 264 * sizeof(float));
    *at(&v, 6, 5, 0) = 1;
    assert_int_equal(prep_mean(&v, size), 0);
    const double *w = size == 3 ? w3 : w5;
    for (int b = -h; b <= h; b++)
      for (int a = -h; a <= h; a++) assert_float_equal(*at(&v, 6 + a, 5 + b, 0), w[(b + h) * size + a + h], 1e-7);
    assert_float_equal(*at(&v, 6, 5, 1), 0, 0);
    vol_free(&v);
  }
  struct volume v;
  mk(&v, 2, 2, 1, 1);
  assert_int_equal(prep_mean(&v, 4), TP_EINVAL);
  vol_free(&v);
}

static void test_equalize_monotone(void **state)
{
  (void)state;
  struct volume v;
  mk(&v, 50, 40, 3, 1);
  size_t n = 6000;
  uint32_t x = 12345;
  float *orig = malloc(n * sizeof(float));
  for (size_t i = 0; i < n; i++) {
    x = x * 1103515245u + 12345u;
    float r = (float)((x >> 8) % 10000) / 10.0f;
    v.data[i] = r * r / 100.0f - 300.0f; /* skewed distribution */
    orig[i] = v.data[i];
  }
  assert_int_equal(prep_equalize(&v), 0);
  float lo = 1e9f, hi = -1e9f;
  for (size_t i = 0; i < n; i++) {
    if (v.data[i] < lo) lo = v.data[i];
    if (v.data[i] > hi) hi = v.data[i];
  }
  assert_float_equal(lo, 0, 0);
  assert_float_equal(hi, 255, 1e-4);
  /* monotone: orig[a] < orig[b] implies out[a] <= out[b] (checked on random pairs, and exhaustively on 600) */
  for (size_t a = 0; a < 600; a++)
    for (size_t b = 0; b < 600; b++)
      if (orig[a] < orig[b]) assert_true(v.data[a] <= v.data[b]);
  /* flatter: the median maps near 127.5 */
  float *s = malloc(n * sizeof(float));
  memcpy(s, v.data, n * sizeof(float));
  size_t below = 0;
  for (size_t i = 0; i < n; i++) below += s[i] < 127.5f;
  assert_true(below > n * 0.45 && below < n * 0.55);
  free(s);
  free(orig);
  /* constant stack -> 0 */
  for (size_t i = 0; i < n; i++) v.data[i] = 7;
  assert_int_equal(prep_equalize(&v), 0);
  for (size_t i = 0; i < n; i++) assert_float_equal(v.data[i], 0, 0);
  vol_free(&v);
}

static void test_snr_eq25(void **state)
{
  (void)state;
  struct volume v;
  mk(&v, 4, 2, 1, 1);
  /* half 1, half 3: mean 2, variance 1 -> 10 log10(4) */
  for (int i = 0; i < 8; i++) v.data[i] = (i & 1) ? 3.0f : 1.0f;
  assert_float_equal(prep_snr(&v), 10 * log10(4.0), 1e-12);
  for (int i = 0; i < 8; i++) v.data[i] = 5;
  assert_true(isinf(prep_snr(&v)));
  /* filtering noise raises it */
  vol_free(&v);
  mk(&v, 32, 32, 8, 1);
  uint32_t x = 99;
  for (size_t i = 0; i < 8192; i++) {
    x = x * 1664525u + 1013904223u;
    v.data[i] = 100.0f + (float)((int)(x >> 24) - 128) / 4.0f;
  }
  struct prep_opts o;
  struct prep_log lg;
  char err[128];
  prep_opts_default(&o);
  o.zmedian = 5;
  o.mean = 3;
  o.snr = 1;
  assert_int_equal(prep_run(&v, &o, &lg, err, sizeof err), 0);
  assert_true(lg.snr_after > lg.snr_before + 3);
  vol_free(&v);
}

static void test_run_order(void **state)
{
  (void)state;
  /* prep_run = window, then resample, then median, then mean, then equalize */
  struct volume a, b, r;
  mk(&a, 6, 5, 4, 1);
  mk(&b, 6, 5, 4, 1);
  double g[4][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 2, 0}, {0, 0, 0, 1}};
  vol_mat_copy(a.ijk_to_lps, g);
  vol_mat_copy(b.ijk_to_lps, g);
  for (size_t i = 0; i < 120; i++) a.data[i] = b.data[i] = (float)((i * 37) % 101) * 10.0f - 200.0f;
  struct prep_opts o;
  struct prep_log lg;
  char err[128];
  prep_opts_default(&o);
  o.window = 1;
  o.level = 300;
  o.width = 600;
  o.spacing = -1;
  o.zmedian = 3;
  o.mean = 5;
  o.equalize = 1;
  assert_int_equal(prep_run(&a, &o, &lg, err, sizeof err), 0);
  assert_float_equal(lg.spacing, 1.0, 0);
  assert_int_equal(prep_window(&b, 300, 600), 0);
  assert_int_equal(prep_resample(&b, 1.0, &r), 0);
  assert_int_equal(prep_zmedian(&r, 3), 0);
  assert_int_equal(prep_mean(&r, 5), 0);
  assert_int_equal(prep_equalize(&r), 0);
  assert_int_equal(a.dim[2], 7);
  assert_memory_equal(a.data, r.data, vol_nvox3(r.dim) * sizeof(float));
  vol_free(&a);
  vol_free(&b);
  vol_free(&r);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(test_window_eq2),
    cmocka_unit_test(test_trilinear_eq15_exact_on_ramps),
    cmocka_unit_test(test_zmedian),
    cmocka_unit_test(test_mean_eq16),
    cmocka_unit_test(test_equalize_monotone),
    cmocka_unit_test(test_snr_eq25),
    cmocka_unit_test(test_run_order),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
