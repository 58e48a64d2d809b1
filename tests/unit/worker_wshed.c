/* Unit tests of worker/seg/wshed.c: the marker-controlled watershed recovers a noisy sphere from
 * a seed (tp_test_vol.h's noisy ball beside a brighter one: Dice > 0.9 against the truth), the same twice; a seed outside the grid is refused. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "tp_err.h"
#include "tp_test_vol.h"
#include "vol.h"
#include "wshed.h"

static void sphere_from_seed(void **st)
{
  (void)st;
  struct volume v;
  struct mask t, a, b;
  tp_test_noisy_ball(&v, &t);
  struct wshed_params p;
  wshed_params_default(&p);
  struct wshed_stats s;
  int seed[3] = {20, 24, 24};
  assert_int_equal(wshed_segment(&v, seed, &p, &a, &s, NULL, 0), 0);
  size_t N = vol_nvox3(v.dim);
  double dice = tp_test_dice(&a, &t);
  print_message("dice %.4f, seed mean %.1f sd %.1f\n", dice, s.seed_mean, s.seed_sd);
  assert_true(dice > 0.9);
  assert_true(s.organ_marker > 0 && s.background_marker > 0);
  assert_int_equal(wshed_segment(&v, seed, &p, &b, NULL, NULL, 0), 0);
  assert_memory_equal(a.data, b.data, N);
  mask_free(&a);
  mask_free(&b);
  int out[3] = {20, 48, 24};
  assert_int_equal(wshed_segment(&v, out, &p, &a, NULL, NULL, 0), TP_ESEED);
  mask_free(&t);
  vol_free(&v);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(sphere_from_seed),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
