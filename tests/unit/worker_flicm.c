/* Unit tests of worker/seg/flicm.c: under strong noise FLICM misclassifies fewer voxels than FCM
 * (the point of its fuzzy factor), on a three-class volume with a known answer; the result is the
 * same twice and with a different thread count; bad parameters and an empty domain are refused;
 * the result says whether the tolerance or the iteration cap stopped it. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "clus.h"
#include "flicm.h"
#include "tp_err.h"
#include "tp_test_vol.h"
#include "vol.h"

/* the three slabs of tp_test_three_class with noise sd 30: the classes overlap */
static void noisy_three(struct volume *v, struct mask *t) { tp_test_three_class_sd(v, t, 30, 7); }

static void flicm_beats_fcm_under_noise(void **st)
{
  (void)st;
  struct volume v;
  struct mask t, f, l;
  noisy_three(&v, &t);
  struct clus_params cp;
  clus_params_default(&cp);
  cp.method = CLUS_FCM;
  assert_int_equal(clus_segment(&v, NULL, &cp, &f, NULL, NULL, 0), 0);
  struct flicm_params p;
  flicm_params_default(&p);
  struct flicm_result r;
  assert_int_equal(flicm_segment(&v, NULL, &p, &l, &r, NULL, 0), 0);
  size_t N = vol_nvox3(v.dim), ef = tp_test_wrong(&f, &t), el = tp_test_wrong(&l, &t);
  print_message("misclassified: fcm %zu (%.1f %%), flicm %zu (%.1f %%), %d iterations\n", ef, 100.0 * ef / N, el,
                100.0 * el / N, r.iterations);
  assert_true(ef > 0.10 * N); /* the noise is strong enough to matter for FCM */
  assert_true(el < 0.5 * ef); /* FLICM halves it at least */
  assert_true(r.centre[0] < r.centre[1] && r.centre[1] < r.centre[2]);
  assert_true(fabs(r.centre[1] - 120) < 10);
  /* stopped by its tolerance, before the cap; with a cap of 2 the cap stops it, and says so */
  assert_true(r.converged && r.iterations < p.max_iter);
  p.max_iter = 2;
  mask_free(&l);
  assert_int_equal(flicm_segment(&v, NULL, &p, &l, &r, NULL, 0), 0);
  assert_int_equal(r.iterations, 2);
  assert_false(r.converged);
  mask_free(&f);
  mask_free(&l);
  mask_free(&t);
  vol_free(&v);
}

static void flicm_is_deterministic(void **st)
{
  (void)st;
  struct volume v;
  struct mask t, a, b, c;
  noisy_three(&v, &t);
  struct flicm_params p;
  flicm_params_default(&p);
  p.nthreads = 1;
  assert_int_equal(flicm_segment(&v, NULL, &p, &a, NULL, NULL, 0), 0);
  assert_int_equal(flicm_segment(&v, NULL, &p, &b, NULL, NULL, 0), 0);
  p.nthreads = 3;
  assert_int_equal(flicm_segment(&v, NULL, &p, &c, NULL, NULL, 0), 0);
  assert_memory_equal(a.data, b.data, vol_nvox3(v.dim));
  assert_memory_equal(a.data, c.data, vol_nvox3(v.dim));
  mask_free(&a);
  mask_free(&b);
  mask_free(&c);
  /* a domain: outside it the labels are 0 */
  struct mask dom;
  assert_int_equal(mask_alloc(&dom, t.dim), 0);
  for (size_t i = 0; i < vol_nvox3(t.dim); i++) dom.data[i] = (i / 40) % 40 < 20;
  assert_int_equal(flicm_segment(&v, &dom, &p, &a, NULL, NULL, 0), 0);
  for (size_t i = 0; i < vol_nvox3(t.dim); i++) assert_true(dom.data[i] ? a.data[i] >= 1 : a.data[i] == 0);
  mask_free(&a);
  /* refusals */
  p.k = 1;
  assert_int_equal(flicm_segment(&v, NULL, &p, &a, NULL, NULL, 0), TP_EINVAL);
  flicm_params_default(&p);
  memset(dom.data, 0, vol_nvox3(t.dim));
  assert_int_equal(flicm_segment(&v, &dom, &p, &a, NULL, NULL, 0), TP_EEMPTY);
  mask_free(&dom);
  mask_free(&t);
  vol_free(&v);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(flicm_beats_fcm_under_noise),
    cmocka_unit_test(flicm_is_deterministic),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
