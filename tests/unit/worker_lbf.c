/* Unit tests of worker/seg/lbf.c and lbfmp.c with known answers: H and delta, the stability
 * bound, a sphere in noise, a two-region image under a strong bias field, and determinism across
 * thread counts (two and four phases, inside a domain: the in-place step's slab edges), the
 * scratch-image option giving the same mask, the length weight in the noise's units, and the
 * convergence rule (converged when the mask stopped changing; a front fitting noise reaches the cap),
 * the noise estimate (mr-brain's start rule and nu_noise use it). The Gaussian kernel they smooth with is tested in
 * worker_gauss.c. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "lbf.h"
#include "lbfmp.h"
#include "tp_err.h"
#include "tp_test.h"
#include "vol.h"

static uint64_t rng_state;

static double dice(const uint8_t *a, const uint8_t *b, size_t n)
{
  size_t ab = 0, na = 0, nb = 0;
  for (size_t i = 0; i < n; i++) {
    na += a[i] != 0;
    nb += b[i] != 0;
    ab += a[i] && b[i];
  }
  return na + nb ? 2.0 * ab / (na + nb) : 1.0;
}

static void heaviside_delta(void **st)
{
  (void)st;
  double eps = 1.5;
  assert_true(lbf_heaviside(-2, eps) == 0.0 && lbf_heaviside(2, eps) == 1.0);
  assert_true(fabs(lbf_heaviside(0, eps) - 0.5) < 1e-12);
  assert_true(lbf_delta(-1.6, eps) == 0.0 && lbf_delta(1.6, eps) == 0.0);
  assert_true(fabs(lbf_delta(0, eps) - 1.0 / eps) < 1e-12);
  /* delta is H's derivative and integrates to 1 */
  double integ = 0, h = 1e-4;
  for (double x = -eps; x < eps; x += h) integ += lbf_delta(x + h / 2, eps) * h;
  assert_true(fabs(integ - 1.0) < 1e-6);
  for (double x = -1.4; x < 1.4; x += 0.1) {
    double d = (lbf_heaviside(x + 1e-6, eps) - lbf_heaviside(x - 1e-6, eps)) / 2e-6;
    assert_true(fabs(d - lbf_delta(x, eps)) < 1e-5);
    assert_true(fabs(lbf_heaviside(x, eps) + lbf_heaviside(-x, eps) - 1.0) < 1e-12);
  }
}

static void stability_bound(void **st)
{
  (void)st;
  struct lbf_params p;
  lbf_params_default(&p);
  /* 3 tau0 * 2d (mu + nu delta_max) <= 1 for the variable step; tau0 for the constant one */
  double b = lbf_tau_bound(&p, 3);
  assert_true(fabs(3 * b * 6 * (p.mu + p.nu / p.eps) - 1.0) < 1e-12);
  p.variable_step = 0;
  assert_true(fabs(lbf_tau_bound(&p, 3) - 3 * b) < 1e-15);
  /* a tau0 above the bound is lowered to it, and the run stays bounded */
  p.variable_step = 1;
  p.tau0 = 1.0;
  p.max_iter = 5;
  struct volume v;
  int dim[4] = {16, 16, 16, 1};
  assert_int_equal(vol_alloc(&v, dim), 0);
  struct mask init;
  assert_int_equal(mask_alloc(&init, dim), 0);
  for (size_t i = 0; i < 4096; i++) {
    v.data[i] = (float)(i % 7);
    init.data[i] = (i / 16) % 16 < 8;
  }
  struct mask out;
  struct lbf_stats s;
  assert_int_equal(lbf_segment(&v, NULL, &init, &p, &out, &s, NULL, 0), 0);
  assert_true(s.tau_lowered);
  assert_true(fabs(s.tau0 - b) < 1e-15);
  mask_free(&out);
  mask_free(&init);
  vol_free(&v);
}

/* A sphere (radius 11, intensity 200) in background 100 with noise sd 25, started from an
 * off-centre cube: the level set must find the sphere. */
static void make_sphere(struct volume *v, struct mask *truth, struct mask *init)
{
  int dim[4] = {48, 48, 40, 1};
  assert_int_equal(vol_alloc(v, dim), 0);
  assert_int_equal(mask_alloc(truth, dim), 0);
  assert_int_equal(mask_alloc(init, dim), 0);
  rng_state = 12345;
  for (int z = 0; z < 40; z++)
    for (int y = 0; y < 48; y++)
      for (int x = 0; x < 48; x++) {
        size_t i = ((size_t)z * 48 + y) * 48 + x;
        double r = sqrt((x - 23.3) * (x - 23.3) + (y - 24.1) * (y - 24.1) + (z - 19.6) * (z - 19.6));
        truth->data[i] = r < 11;
        v->data[i] = (float)((r < 11 ? 200 : 100) + 25 * tp_test_nrand(&rng_state));
        init->data[i] = abs(x - 27) < 6 && abs(y - 21) < 6 && abs(z - 22) < 6;
      }
}

static void sphere_in_noise(void **st)
{
  (void)st;
  struct volume v;
  struct mask truth, init, out;
  make_sphere(&v, &truth, &init);
  struct lbf_params p;
  lbf_params_default(&p);
  struct lbf_stats s;
  assert_int_equal(lbf_segment(&v, NULL, &init, &p, &out, &s, NULL, 0), 0);
  double d = dice(out.data, truth.data, vol_nvox3(v.dim));
  double d0 = dice(init.data, truth.data, vol_nvox3(v.dim));
  print_message("sphere: dice %.4f (init %.4f), %d iterations, converged %d\n", d, d0,
                s.iterations, s.converged);
  assert_true(d0 < 0.5);
  assert_true(d > 0.95);
  assert_true(s.converged);
  mask_free(&out);
  /* the constant step reaches the same answer */
  p.variable_step = 0;
  assert_int_equal(lbf_segment(&v, NULL, &init, &p, &out, &s, NULL, 0), 0);
  assert_true(dice(out.data, truth.data, vol_nvox3(v.dim)) > 0.95);
  mask_free(&out);
  mask_free(&truth);
  mask_free(&init);
  vol_free(&v);
}

/* The length weight in the noise's units: the noise s.d. estimated from the image is the one
 * added (white Gaussian, on a fixed [0, 255] scale so the scaled s.d. is the added one), nu is
 * nu_noise lambda 2 s^2, and on a noisy sphere (contrast 100, s.d. 45: a voxel-wise threshold
 * errs on 13 % of the voxels) the noise-scaled length term leaves fewer wrong voxels than the
 * fixed default nu from the same start. */
static void noise_scaled_length(void **st)
{
  (void)st;
  int dim[4] = {48, 48, 40, 1};
  size_t N = 48 * 48 * 40;
  struct volume v;
  struct mask truth, init, out;
  assert_int_equal(vol_alloc(&v, dim), 0);
  assert_int_equal(mask_alloc(&truth, dim), 0);
  assert_int_equal(mask_alloc(&init, dim), 0);
  struct lbf_params p;
  lbf_params_default(&p);
  p.lo = 0;
  p.hi = 255;
  struct lbf_stats s;
  const double sds[2] = {10, 45};
  size_t wrong[2] = {0, 0};
  for (int k = 0; k < 2; k++) {
    rng_state = 777;
    for (int z = 0; z < 40; z++)
      for (int y = 0; y < 48; y++)
        for (int x = 0; x < 48; x++) {
          size_t i = ((size_t)z * 48 + y) * 48 + x;
          double r = sqrt((x - 23.3) * (x - 23.3) + (y - 24.1) * (y - 24.1) + (z - 19.6) * (z - 19.6));
          truth.data[i] = r < 13;
          v.data[i] = (float)((r < 13 ? 200 : 100) + sds[k] * tp_test_nrand(&rng_state));
          init.data[i] = abs(x - 25) < 8 && abs(y - 23) < 8 && abs(z - 20) < 8;
        }
    p.nu_noise = LBF_NU_NOISE;
    assert_int_equal(lbf_segment(&v, NULL, &init, &p, &out, &s, NULL, 0), 0);
    print_message("noise sd %.0f: estimated %.2f, nu %.4f\n", sds[k], s.noise_sd, s.nu);
    assert_true(fabs(s.noise_sd - sds[k]) < 0.1 * sds[k]);
    assert_true(fabs(s.nu - LBF_NU_NOISE * p.lambda1 * 2 * s.noise_sd * s.noise_sd) < 1e-9 * s.nu);
    if (k == 1) {
      for (size_t i = 0; i < N; i++) wrong[0] += out.data[i] != truth.data[i];
      mask_free(&out);
      p.nu_noise = 0;
      assert_int_equal(lbf_segment(&v, NULL, &init, &p, &out, &s, NULL, 0), 0);
      assert_true(s.noise_sd == 0 && s.nu == p.nu);
      for (size_t i = 0; i < N; i++) wrong[1] += out.data[i] != truth.data[i];
      print_message("wrong voxels: noise-scaled nu %zu, fixed nu %zu\n", wrong[0], wrong[1]);
      assert_true(wrong[0] < wrong[1]);
    }
    mask_free(&out);
  }
  mask_free(&truth);
  mask_free(&init);
  vol_free(&v);
}

/* Two regions (an ellipsoid at 150 in 100) under a multiplicative bias 0.5..1.5 along x, so that
 * the object's dark end is darker than the background's bright end: no global threshold works,
 * the local fits do. */
static void bias_field(void **st)
{
  (void)st;
  int dim[4] = {64, 40, 32, 1};
  struct volume v;
  struct mask truth, init, out;
  assert_int_equal(vol_alloc(&v, dim), 0);
  assert_int_equal(mask_alloc(&truth, dim), 0);
  assert_int_equal(mask_alloc(&init, dim), 0);
  rng_state = 777;
  size_t n = vol_nvox3(dim);
  for (int z = 0; z < 32; z++)
    for (int y = 0; y < 40; y++)
      for (int x = 0; x < 64; x++) {
        size_t i = ((size_t)z * 40 + y) * 64 + x;
        double q = (x - 31.5) * (x - 31.5) / (24.0 * 24) + (y - 19.5) * (y - 19.5) / (12.0 * 12) +
                   (z - 15.5) * (z - 15.5) / (10.0 * 10);
        truth.data[i] = q < 1;
        double bias = 0.5 + x / 63.0;
        v.data[i] = (float)(bias * (q < 1 ? 150 : 100) + 4 * tp_test_nrand(&rng_state));
        init.data[i] = abs(x - 32) < 12 && abs(y - 20) < 5 && abs(z - 16) < 4;
      }
  /* no global threshold separates it */
  double best = 0;
  for (int t = 40; t < 230; t += 2) {
    size_t ab = 0, na = 0, nb = 0;
    for (size_t i = 0; i < n; i++) {
      int a = v.data[i] > t;
      na += a;
      nb += truth.data[i];
      ab += a && truth.data[i];
    }
    double d = 2.0 * ab / (na + nb);
    if (d > best) best = d;
  }
  struct lbf_params p;
  lbf_params_default(&p);
  struct lbf_stats s;
  assert_int_equal(lbf_segment(&v, NULL, &init, &p, &out, &s, NULL, 0), 0);
  double d = dice(out.data, truth.data, n);
  print_message("bias: dice %.4f (best global threshold %.4f), %d iterations\n", d, best,
                s.iterations);
  assert_true(best < 0.85);
  assert_true(d > 0.93);
  mask_free(&out);
  mask_free(&truth);
  mask_free(&init);
  vol_free(&v);
}

static void deterministic(void **st)
{
  (void)st;
  struct volume v;
  struct mask truth, init, a, b;
  make_sphere(&v, &truth, &init);
  struct lbf_params p;
  lbf_params_default(&p);
  p.max_iter = 40;
  p.nthreads = 1;
  assert_int_equal(lbf_segment(&v, NULL, &init, &p, &a, NULL, NULL, 0), 0);
  p.nthreads = 3;
  assert_int_equal(lbf_segment(&v, NULL, &init, &p, &b, NULL, NULL, 0), 0);
  assert_memory_equal(a.data, b.data, vol_nvox3(v.dim));
  mask_free(&b);
  p.nthreads = 3;
  assert_int_equal(lbf_segment(&v, NULL, &init, &p, &b, NULL, NULL, 0), 0);
  assert_memory_equal(a.data, b.data, vol_nvox3(v.dim));
  mask_free(&a);
  mask_free(&b);
  mask_free(&truth);
  mask_free(&init);
  vol_free(&v);
}

/* Three nested tissues (CSF 60, GM 120, WM 180, noise sd 12) inside a ball-shaped domain,
 * four-phase LBF with interior fits from a rough start: the same labels for 1, 2 and 5 threads
 * (every slab edge of the in-place step falls somewhere else), and with img_scratch. */
static void deterministic_multiphase(void **st)
{
  (void)st;
  int dim[4] = {40, 36, 30, 1};
  struct volume v, w;
  struct mask dom, init, a, b, t3, a3;
  assert_int_equal(vol_alloc(&v, dim), 0);
  assert_int_equal(vol_alloc(&w, dim), 0);
  assert_int_equal(mask_alloc(&t3, dim), 0);
  assert_int_equal(mask_alloc(&a3, dim), 0);
  assert_int_equal(mask_alloc(&dom, dim), 0);
  assert_int_equal(mask_alloc(&init, dim), 0);
  rng_state = 4242;
  size_t n = vol_nvox3(dim);
  for (int z = 0; z < 30; z++)
    for (int y = 0; y < 36; y++)
      for (int x = 0; x < 40; x++) {
        size_t i = ((size_t)z * 36 + y) * 40 + x;
        double r = sqrt((x - 19.5) * (x - 19.5) + (y - 17.2) * (y - 17.2) + (z - 14.6) * (z - 14.6));
        int l = r < 6 ? 3 : r < 10 ? 2 : 1;
        dom.data[i] = r < 14;
        v.data[i] = (float)(l * 60 + 12 * tp_test_nrand(&rng_state));
        double q = sqrt((x - 18.0) * (x - 18.0) + (y - 18.5) * (y - 18.5) + (z - 15.5) * (z - 15.5));
        init.data[i] = dom.data[i] ? (q < 4 ? 3 : q < 8 ? 2 : 1) : 0;
        t3.data[i] = dom.data[i] && l == 3;
      }
  memcpy(w.data, v.data, sizeof(float) * n);
  struct lbf_params p;
  lbf_params_default(&p);
  p.fit_shrink = 1.5;
  p.max_iter = 60;
  p.nthreads = 1;
  assert_int_equal(lbfmp_segment(&v, &dom, &init, &p, &a, NULL, NULL, 0), 0);
  int nts[2] = {2, 5};
  for (int k = 0; k < 2; k++) {
    p.nthreads = nts[k];
    assert_int_equal(lbfmp_segment(&v, &dom, &init, &p, &b, NULL, NULL, 0), 0);
    assert_memory_equal(a.data, b.data, n);
    mask_free(&b);
  }
  p.img_scratch = 1; /* w is overwritten, the labels are the same */
  assert_int_equal(lbfmp_segment(&w, &dom, &init, &p, &b, NULL, NULL, 0), 0);
  assert_memory_equal(a.data, b.data, n);
  assert_true(memcmp(w.data, v.data, sizeof(float) * n) != 0);
  /* and it found the WM ball, from a start that was off by 2 voxels */
  for (size_t i = 0; i < n; i++) a3.data[i] = a.data[i] == 3;
  double d3 = dice(a3.data, t3.data, n);
  for (size_t i = 0; i < n; i++) a3.data[i] = init.data[i] == 3;
  double d0 = dice(a3.data, t3.data, n);
  print_message("multiphase: WM dice %.4f (start %.4f)\n", d3, d0);
  assert_true(d3 > 0.9 && d3 > d0);
  mask_free(&t3);
  mask_free(&a3);
  mask_free(&a);
  mask_free(&b);
  mask_free(&dom);
  mask_free(&init);
  vol_free(&v);
  vol_free(&w);
}

/* The convergence rule means "the mask stopped changing": on the sphere in noise the run stops
 * before the cap with converged set, and the window Dice it reports is the Dice of the masks of
 * runs capped at T and T - 10 iterations (T = where it stopped, computed here independently),
 * at least 1 - conv_tol; capped one iteration earlier the same run is not converged and its
 * window Dice is below the tolerance (else the rule would have stopped it there). */
static void converges_when_still(void **st)
{
  (void)st;
  struct volume v;
  struct mask truth, init, out, prev;
  make_sphere(&v, &truth, &init);
  size_t N = vol_nvox3(v.dim);
  struct lbf_params p;
  lbf_params_default(&p);
  struct lbf_stats s, s1;
  assert_int_equal(lbf_segment(&v, NULL, &init, &p, &out, &s, NULL, 0), 0);
  int T = s.iterations;
  print_message("still: stopped at %d of %d, window dice %.6f\n", T, p.max_iter, s.window_dice);
  assert_true(s.converged && T < p.max_iter && T >= p.conv_window);
  assert_true(s.window_dice >= 1.0 - p.conv_tol);
  p.max_iter = T - p.conv_window;
  assert_int_equal(lbf_segment(&v, NULL, &init, &p, &prev, &s1, NULL, 0), 0);
  double d = dice(out.data, prev.data, N);
  print_message("still: dice(mask_T, mask_T-10) %.6f\n", d);
  assert_true(fabs(d - s.window_dice) < 1e-12);
  mask_free(&prev);
  p.max_iter = T - 1;
  assert_int_equal(lbf_segment(&v, NULL, &init, &p, &prev, &s1, NULL, 0), 0);
  assert_true(!s1.converged && s1.iterations == T - 1);
  assert_true(s1.window_dice < 1.0 - p.conv_tol);
  mask_free(&prev);
  mask_free(&out);
  mask_free(&truth);
  mask_free(&init);
  vol_free(&v);
}

/* A front that never settles: a small ball (1.9 k voxels) in pure noise (100 + 30 N(0, 1), no
 * edge anywhere) keeps fitting the noise, its boundary voxels flipping in and out, so the run
 * reaches its cap with converged 0; its window Dice (that of the masks capped at 90 and 80
 * iterations) is far below 1 - conv_tol, though the net volume change over the window is below
 * 2e-4 of the 64^3 domain (the earlier rule, scaled to the domain and to the net change, called
 * it converged). */
static void unsettled_front_reaches_cap(void **st)
{
  (void)st;
  int dim[4] = {64, 64, 64, 1};
  size_t N = 64 * 64 * 64;
  struct volume v;
  struct mask init, out, prev;
  assert_int_equal(vol_alloc(&v, dim), 0);
  assert_int_equal(mask_alloc(&init, dim), 0);
  rng_state = 99;
  for (int z = 0; z < 64; z++)
    for (int y = 0; y < 64; y++)
      for (int x = 0; x < 64; x++) {
        size_t i = ((size_t)z * 64 + y) * 64 + x;
        v.data[i] = (float)(100 + 30 * tp_test_nrand(&rng_state));
        init.data[i] = (x - 31.5) * (x - 31.5) + (y - 31.5) * (y - 31.5) + (z - 31.5) * (z - 31.5) < 64;
      }
  struct lbf_params p;
  lbf_params_default(&p);
  p.max_iter = 90;
  struct lbf_stats s, s1;
  assert_int_equal(lbf_segment(&v, NULL, &init, &p, &out, &s, NULL, 0), 0);
  p.max_iter = 80;
  assert_int_equal(lbf_segment(&v, NULL, &init, &p, &prev, &s1, NULL, 0), 0);
  size_t a = 0, b = 0;
  for (size_t i = 0; i < N; i++) {
    a += out.data[i];
    b += prev.data[i];
  }
  print_message("unsettled: %d iterations, converged %d, window dice %.6f, volume %zu -> %zu, net "
                "change over the window %lld (%.1e of the domain)\n", s.iterations, s.converged,
                s.window_dice, b, a, s.last_volume_change, (double)s.last_volume_change / N);
  assert_true(!s.converged && s.iterations == 90);
  assert_true(s.window_dice < 0.99);
  assert_true(fabs(dice(out.data, prev.data, N) - s.window_dice) < 1e-12);
  assert_true(s.last_volume_change == llabs((long long)a - (long long)b));
  assert_true((double)s.last_volume_change <= 2e-4 * N);
  mask_free(&out);
  mask_free(&prev);
  mask_free(&init);
  vol_free(&v);
}

/* lbf_noise_sd: the noise's s.d., not the image's (whose s.d. the slabs make 70 and more): three
 * slabs 120 apart (steps in x and in z) with Gaussian noise of s.d. 10 and 30 give 10 and 30
 * within 10 %, inside a domain too (the fronts' residuals, 3 % of them here, push the median up:
 * 7 % at s.d. 10) */
static void noise_estimate(void **st)
{
  (void)st;
  int dim[4] = {64, 64, 40, 1};
  struct volume v;
  struct mask dom;
  assert_int_equal(vol_alloc(&v, dim), 0);
  assert_int_equal(mask_alloc(&dom, dim), 0);
  size_t N = vol_nvox3(dim);
  for (int k = 0; k < 2; k++) {
    double sd = k ? 30 : 10;
    uint64_t rs = 3;
    for (size_t i = 0; i < N; i++) {
      int x = (int)(i % 64), z = (int)(i / (64 * 64));
      v.data[i] = (float)(100 + 120 * (x / 22) + 120 * (z >= 20) + sd * tp_test_nrand(&rs));
      dom.data[i] = x >= 8;
    }
    double a = lbf_noise_sd(&v, NULL), b = lbf_noise_sd(&v, dom.data);
    print_message("noise s.d. %.0f: estimated %.2f, in the domain %.2f\n", sd, a, b);
    assert_true(fabs(a - sd) < 0.1 * sd);
    assert_true(fabs(b - sd) < 0.1 * sd);
  }
  memset(dom.data, 0, N);
  assert_true(lbf_noise_sd(&v, dom.data) == 0);
  mask_free(&dom);
  vol_free(&v);
}

/* Thick slices (lbf.h, "Lengths"): the steps of a 1 x 1 x 2 mm grid, the start's distances along
 * z, the bound, and the length and distance terms alone (lambda 0: a ball of radius 12 mm under
 * curvature flow for the same time) on 1 mm and on 2 mm slices: with the spacing honoured the
 * 2 mm mask is the 1 mm mask's every second slice up to a voxel's rounding; counted as 1 mm
 * slices the ball is an ellipsoid flattened by 2 along z to the scheme and shrinks otherwise. */
static void ball_volume(struct volume *v, struct mask *init, int dz)
{
  int dim[4] = {40, 40, 40 / dz, 1};
  assert_int_equal(vol_alloc(v, dim), 0);
  assert_int_equal(mask_alloc(init, dim), 0);
  v->ijk_to_lps[2][2] = dz;
  init->ijk_to_lps[2][2] = dz;
  for (int z = 0; z < 40; z += dz)
    for (int y = 0; y < 40; y++)
      for (int x = 0; x < 40; x++) {
        double r = sqrt((x - 19.3) * (x - 19.3) + (y - 20.1) * (y - 20.1) + (z - 20.2) * (z - 20.2));
        size_t i = ((size_t)(z / dz) * 40 + y) * 40 + x;
        v->data[i] = (float)(x + y);
        init->data[i] = r < 12;
      }
}

static void thick_slices(void **st)
{
  (void)st;
  struct lbf_params p;
  lbf_params_default(&p);
  /* the steps: spacing over the finest, a rounded 1 mm counted as 1 */
  struct volume g;
  int gd[4] = {8, 8, 12, 1};
  assert_int_equal(vol_alloc(&g, gd), 0);
  g.ijk_to_lps[0][0] = g.ijk_to_lps[1][1] = 0.8;
  g.ijk_to_lps[2][2] = 2.0;
  double h[3];
  lbf_grid_steps(&g, &p, h);
  assert_true(h[0] == 1 && h[1] == 1 && h[2] == 1);
  p.spacing = 1;
  lbf_grid_steps(&g, &p, h);
  assert_true(h[0] == 1 && h[1] == 1 && fabs(h[2] - 2.5) < 1e-12);
  g.ijk_to_lps[0][0] = g.ijk_to_lps[1][1] = 1.0;
  g.ijk_to_lps[2][2] = 1.0000001;
  lbf_grid_steps(&g, &p, h);
  assert_true(h[0] == 1 && h[1] == 1 && h[2] == 1);
  vol_free(&g);
  /* the bound: exactly the cubic one at h = 1; 2 (1 + 1 + 1/4) instead of 2 d on 1 x 1 x 2 */
  double h1[3] = {1, 1, 1}, h2[3] = {1, 1, 2};
  assert_true(lbf_tau_bound_h(&p, h1) == lbf_tau_bound(&p, 3));
  assert_true(fabs(lbf_tau_bound_h(&p, h2) - lbf_tau_bound(&p, 3) * 3 / 2.25) < 1e-15);
  /* the start's distances: the inside is z < 5 and x < 3; along x 0.5, 1.5, 2.5 from the
   * boundary, along z h_z / 2 = 1 and then 1 + 2 = 3 (the band); unit steps give 0.5, 1.5 */
  uint8_t in[8 * 8 * 12];
  float phi[8 * 8 * 12];
  for (int i = 0; i < 8 * 8 * 12; i++) in[i] = i / 64 < 5 || i % 8 < 3;
  lbf__init_phi(in, gd, h2, 3.0, 1, phi);
#define PHI(x, y, z) phi[((z) * 8 + (y)) * 8 + (x)]
  assert_true(PHI(6, 4, 4) == 1.0f && PHI(6, 4, 3) == 3.0f && PHI(6, 4, 5) == -1.0f && PHI(6, 4, 6) == -3.0f);
  assert_true(PHI(2, 4, 9) == 0.5f && PHI(1, 4, 9) == 1.5f && PHI(3, 4, 9) == -0.5f && PHI(5, 4, 9) == -2.5f);
  assert_true(PHI(3, 4, 5) == -0.5f); /* across in x (0.5) and in z (1): the nearer face */
  lbf__init_phi(in, gd, NULL, 3.0, 1, phi);
  assert_true(PHI(6, 4, 4) == 0.5f && PHI(6, 4, 3) == 1.5f && PHI(6, 4, 5) == -0.5f);
#undef PHI
  /* the ball on 1 mm and on 2 mm slices: the length and distance terms only, a constant step
   * under both bounds, the same number of steps */
  struct volume v1, v2;
  struct mask i1, i2, o1, o2;
  ball_volume(&v1, &i1, 1);
  ball_volume(&v2, &i2, 2);
  p.lambda1 = p.lambda2 = 0;
  p.nu = 2.0;
  p.variable_step = 0;
  p.tau0 = 0.05;
  p.max_iter = 120;
  p.conv_tol = 0;
  p.nthreads = 2;
  struct lbf_stats s1, s2;
  assert_int_equal(lbf_segment(&v1, NULL, &i1, &p, &o1, &s1, NULL, 0), 0);
  size_t n1 = 0, n0 = 0;
  for (size_t i = 0; i < vol_nvox3(v1.dim); i++) {
    n1 += o1.data[i] != 0;
    n0 += i1.data[i] != 0;
  }
  double d[2];
  for (int k = 0; k < 2; k++) {
    p.spacing = k == 0;
    assert_int_equal(lbf_segment(&v2, NULL, &i2, &p, &o2, &s2, NULL, 0), 0);
    assert_true(s2.tau0 == 0.05 && s2.iterations == 120);
    size_t ab = 0, na = 0, nb = 0;
    for (size_t i = 0; i < vol_nvox3(v2.dim); i++) {
      int a = o2.data[i] != 0, b = o1.data[i + (i / (40 * 40)) * 40 * 40] != 0;
      na += a;
      nb += b;
      ab += a && b;
    }
    d[k] = 2.0 * ab / (na + nb);
    print_message("curvature flow, 2 mm slices, spacing %s: Dice with the 1 mm mask's slices %.4f "
                  "(%zu vs %zu voxels; 1 mm: %zu of %zu mm^3 left)\n", k == 0 ? "honoured" : "as 1 mm",
                  d[k], na, nb, n1, n0);
    mask_free(&o2);
  }
  assert_true(n1 < 0.9 * n0); /* the flow did shrink the ball */
  assert_true(d[0] > 0.97);
  assert_true(d[0] > d[1] + 0.02);
  mask_free(&o1);
  mask_free(&i1);
  mask_free(&i2);
  vol_free(&v1);
  vol_free(&v2);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(heaviside_delta), cmocka_unit_test(stability_bound),
    cmocka_unit_test(sphere_in_noise), cmocka_unit_test(bias_field),
    cmocka_unit_test(deterministic),   cmocka_unit_test(deterministic_multiphase),
    cmocka_unit_test(noise_scaled_length), cmocka_unit_test(converges_when_still),
    cmocka_unit_test(unsettled_front_reaches_cap), cmocka_unit_test(noise_estimate),
    cmocka_unit_test(thick_slices),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
