/* Unit tests of worker/seg/aco.c: on synthetic volumes with a known answer (three slabs under
 * strong noise; a two-class ball under noise and a bias field) the ant colony finds the classes,
 * with fewer misclassified voxels than K-means on the same volume (its walk's pheromone is
 * spatial); the result is the same twice and with another thread count, another seed gives
 * another colony that is still near the answer; a domain is kept; bad parameters and an empty
 * domain are refused. The result's figures: the estimated noise s.d. near the noise added, the
 * colony's convergence (and a run stopped by its cap said as such). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "aco.h"
#include "clus.h"
#include "tp_err.h"
#include "tp_test_vol.h"
#include "vol.h"

/* the three slabs of tp_test_three_class with noise sd 30: the classes overlap */
static void noisy_three(struct volume *v, struct mask *t) { tp_test_three_class_sd(v, t, 30, 7); }

/* 48 x 48 x 32: a ball of radius 13 (label 2, mean 160) in a background (label 1, mean 100),
 * noise sd 16, times a bias field rising 30 % along x (a coil's falloff) */
static void ball_bias(struct volume *v, struct mask *t)
{
  int dim[4] = {48, 48, 32, 1};
  assert_int_equal(vol_alloc(v, dim), 0);
  assert_int_equal(mask_alloc(t, dim), 0);
  uint64_t rs = 4242;
  for (int z = 0; z < 32; z++)
    for (int y = 0; y < 48; y++)
      for (int x = 0; x < 48; x++) {
        size_t i = ((size_t)z * 48 + y) * 48 + x;
        double r2 = (x - 23.5) * (x - 23.5) + (y - 23.5) * (y - 23.5) + (z - 15.5) * (z - 15.5);
        int c = r2 <= 13 * 13;
        t->data[i] = (uint8_t)(c + 1);
        double bias = 0.85 + 0.3 * x / 47.0;
        v->data[i] = (float)(bias * ((c ? 160 : 100) + 16 * tp_test_nrand(&rs)));
      }
}

static size_t wrong(const struct mask *a, const struct mask *b)
{
  size_t n = 0;
  for (size_t i = 0; i < vol_nvox3(a->dim); i++) n += a->data[i] != b->data[i];
  return n;
}

static size_t kmeans_wrong(const struct volume *v, const struct mask *t, int k)
{
  struct clus_params cp;
  clus_params_default(&cp);
  cp.k = k;
  struct mask m;
  assert_int_equal(clus_segment(v, NULL, &cp, &m, NULL, NULL, 0), 0);
  size_t e = wrong(&m, t);
  mask_free(&m);
  return e;
}

static void aco_three_classes_under_noise(void **st)
{
  (void)st;
  struct volume v;
  struct mask t, a;
  noisy_three(&v, &t);
  struct aco_params p;
  aco_params_default(&p);
  struct aco_result r;
  assert_int_equal(aco_segment(&v, NULL, &p, &a, &r, NULL, 0), 0);
  size_t N = vol_nvox3(v.dim), ek = kmeans_wrong(&v, &t, 3), ea = wrong(&a, &t);
  print_message("misclassified: kmeans %zu (%.1f %%), aco %zu (%.1f %%); %d colony iterations, r %.3f, %zu ants\n",
                ek, 100.0 * ek / N, ea, 100.0 * ea / N, r.iterations, r.radius, r.ants);
  assert_true(ek > 0.10 * N); /* the noise is strong enough to matter for K-means */
  assert_true(ea < 0.5 * ek); /* the walk's spatial pheromone halves it at least */
  assert_int_equal(r.k, 3);
  assert_true(r.centre[0] < r.centre[1] && r.centre[1] < r.centre[2]);
  assert_true(fabs(r.centre[0] - 50) < 15 && fabs(r.centre[1] - 120) < 10 && fabs(r.centre[2] - 180) < 15);
  assert_true(r.ants == N);
  /* the run's figures: the noise's s.d. estimated near the 30 added (eq. 12's h follows it), the
   * ants' groups fewer than the voxels, the colony stopped by its tolerance before the cap */
  print_message("noise_sd %.2f, h %.2f, %zu groups, converged %d\n", r.noise_sd, r.window_h, r.groups, r.converged);
  assert_true(fabs(r.noise_sd - 30) < 4.5);
  assert_true(fabs(r.window_h - p.sim_h * r.noise_sd) < 1e-9);
  assert_true(r.groups > 3 && r.groups < N / 4);
  assert_int_equal(r.walk_steps, p.walk_steps);
  assert_true(r.converged && r.iterations >= 1 && r.iterations <= p.max_iter);
  /* one iteration allowed: stopped by the cap, said so */
  struct aco_params p1 = p;
  p1.max_iter = 1;
  struct mask c1;
  struct aco_result r1;
  assert_int_equal(aco_segment(&v, NULL, &p1, &c1, &r1, NULL, 0), 0);
  assert_int_equal(r1.iterations, 1);
  assert_false(r1.converged);
  mask_free(&c1);
  /* the plain window mean: no similarity width */
  p1 = p;
  p1.sim_h = 0;
  assert_int_equal(aco_segment(&v, NULL, &p1, &c1, &r1, NULL, 0), 0);
  assert_true(r1.window_h == 0 && r1.noise_sd == 0);
  mask_free(&c1);
  /* the colony alone (no walk): its window-mean feature already beats K-means; the walk adds to it */
  p.walk_steps = 0;
  struct mask c;
  assert_int_equal(aco_segment(&v, NULL, &p, &c, &r, NULL, 0), 0);
  size_t ec = wrong(&c, &t);
  print_message("colony alone: %zu (%.1f %%)\n", ec, 100.0 * ec / N);
  assert_true(ec < ek);
  assert_true(ea < ec);
  assert_true(r.ants == 0);
  mask_free(&c);
  mask_free(&a);
  mask_free(&t);
  vol_free(&v);
}

static void aco_two_classes_with_bias(void **st)
{
  (void)st;
  struct volume v;
  struct mask t, a;
  ball_bias(&v, &t);
  struct aco_params p;
  aco_params_default(&p);
  p.k = 2;
  struct aco_result r;
  assert_int_equal(aco_segment(&v, NULL, &p, &a, &r, NULL, 0), 0);
  size_t N = vol_nvox3(v.dim), ek = kmeans_wrong(&v, &t, 2), ea = wrong(&a, &t);
  print_message("misclassified: kmeans %zu (%.2f %%), aco %zu (%.2f %%); centres %.1f %.1f\n", ek, 100.0 * ek / N, ea,
                100.0 * ea / N, r.centre[0], r.centre[1]);
  assert_true(ek > 0.05 * N); /* the bias field and the noise make K-means fail on a part */
  assert_true(ea < 0.04 * N);
  assert_true(ea < 0.5 * ek);
  assert_true(r.centre[0] < r.centre[1]);
  mask_free(&a);
  mask_free(&t);
  vol_free(&v);
}

static void aco_is_deterministic(void **st)
{
  (void)st;
  struct volume v;
  struct mask t, a, b, c, d;
  noisy_three(&v, &t);
  struct aco_params p;
  aco_params_default(&p);
  p.nthreads = 1;
  assert_int_equal(aco_segment(&v, NULL, &p, &a, NULL, NULL, 0), 0);
  assert_int_equal(aco_segment(&v, NULL, &p, &b, NULL, NULL, 0), 0);
  p.nthreads = 3;
  assert_int_equal(aco_segment(&v, NULL, &p, &c, NULL, NULL, 0), 0);
  assert_memory_equal(a.data, b.data, vol_nvox3(v.dim));
  assert_memory_equal(a.data, c.data, vol_nvox3(v.dim));
  /* another seed: other draws, so another mask, still near the answer */
  p.seed = 2;
  assert_int_equal(aco_segment(&v, NULL, &p, &d, NULL, NULL, 0), 0);
  size_t N = vol_nvox3(v.dim), diff = wrong(&a, &d), ea = wrong(&a, &t), ed = wrong(&d, &t);
  print_message("seed 1: %zu wrong, seed 2: %zu wrong, %zu voxels differ\n", ea, ed, diff);
  assert_true(diff > 0);
  assert_true(ed < 0.5 * kmeans_wrong(&v, &t, 3));
  assert_true(fabs((double)ed - (double)ea) < 0.01 * N);
  mask_free(&a);
  mask_free(&b);
  mask_free(&c);
  mask_free(&d);
  /* a domain: outside it the labels are 0 */
  struct mask dom;
  assert_int_equal(mask_alloc(&dom, t.dim), 0);
  for (size_t i = 0; i < vol_nvox3(t.dim); i++) dom.data[i] = (i / 40) % 40 < 20;
  assert_int_equal(aco_segment(&v, &dom, &p, &a, NULL, NULL, 0), 0);
  for (size_t i = 0; i < vol_nvox3(t.dim); i++) assert_true(dom.data[i] ? a.data[i] >= 1 && a.data[i] <= 3 : a.data[i] == 0);
  mask_free(&a);
  /* refusals */
  p.k = 1;
  assert_int_equal(aco_segment(&v, NULL, &p, &a, NULL, NULL, 0), TP_EINVAL);
  aco_params_default(&p);
  p.rho = 0;
  assert_int_equal(aco_segment(&v, NULL, &p, &a, NULL, NULL, 0), TP_EINVAL);
  aco_params_default(&p);
  memset(dom.data, 0, vol_nvox3(t.dim));
  assert_int_equal(aco_segment(&v, &dom, &p, &a, NULL, NULL, 0), TP_EEMPTY);
  mask_free(&dom);
  mask_free(&t);
  vol_free(&v);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(aco_three_classes_under_noise),
    cmocka_unit_test(aco_two_classes_with_bias),
    cmocka_unit_test(aco_is_deterministic),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
