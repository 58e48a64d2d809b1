/* Unit tests of worker/seg/rgrow.c: seeded region growing with local statistics finds a noisy
 * sphere (Dice above 0.95) without reaching a second bright blob it does not touch, and refuses a
 * seed outside the volume. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "rgrow.h"
#include "tp_err.h"
#include "tp_test.h"
#include "vol.h"

static void region_growing(void **st)
{
  (void)st;
  int dim[4] = {40, 40, 40, 1};
  struct volume v;
  assert_int_equal(vol_alloc(&v, dim), 0);
  uint64_t rs = 5;
  size_t n = vol_nvox3(dim), in = 0;
  for (size_t i = 0; i < n; i++) {
    int x = (int)(i % 40), y = (int)(i / 40 % 40), z = (int)(i / 1600);
    int s = (x - 20) * (x - 20) + (y - 20) * (y - 20) + (z - 20) * (z - 20) < 100;
    /* a second bright blob, not connected, must not be reached */
    int s2 = (x - 4) * (x - 4) + (y - 4) * (y - 4) + (z - 4) * (z - 4) < 9;
    in += s;
    v.data[i] = (float)((s || s2 ? 100 : 20) + 8 * tp_test_nrand(&rs));
  }
  struct rgrow_params p;
  rgrow_params_default(&p);
  p.mean_radius_mm = 1;
  p.k = 1;
  p.min_tol = 40; /* half the contrast: the box-mean iso-surface at the midpoint is the sphere */
  struct mask out;
  int seed[3] = {20, 20, 20};
  assert_int_equal(rgrow_segment(&v, NULL, seed, &p, &out, NULL, NULL, NULL, 0), 0);
  size_t got = 0, ab = 0;
  for (size_t i = 0; i < n; i++) {
    int x = (int)(i % 40), y = (int)(i / 40 % 40), z = (int)(i / 1600);
    int s = (x - 20) * (x - 20) + (y - 20) * (y - 20) + (z - 20) * (z - 20) < 100;
    got += out.data[i];
    ab += out.data[i] && s;
  }
  double d = 2.0 * ab / (got + in);
  print_message("region growing dice %.4f (%zu voxels, truth %zu)\n", d, got, in);
  assert_true(d > 0.95);
  assert_int_equal(out.data[4 + 40 * (4 + 40 * 4)], 0);
  mask_free(&out);
  int bad[3] = {40, 0, 0};
  assert_int_equal(rgrow_segment(&v, NULL, bad, &p, &out, NULL, NULL, NULL, 0), TP_ESEED);
  vol_free(&v);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(region_growing)
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
