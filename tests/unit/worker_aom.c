/* Unit tests of worker/seg/aom.c: the area overlap measure of eq. 26 compared through each
 * mask's own geometry (a flip that the geometry states scores 1, the same labels without it do
 * not), and a one-voxel shift of a 10^3 cube scoring exactly 2*900/2000. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "aom.h"
#include "tp_err.h"
#include "vol.h"

/* B holds A's labels flipped along j, with a geometry that says so: the AOM through both
 * geometries is 1; a one-voxel shift of a 10^3 cube gives 2*900/2000 = 0.9. */
static void aom_geometry(void **st)
{
  (void)st;
  int dim[3] = {20, 16, 12};
  struct mask a, b;
  assert_int_equal(mask_alloc(&a, dim), 0);
  assert_int_equal(mask_alloc(&b, dim), 0);
  a.ijk_to_lps[0][0] = 0.8; a.ijk_to_lps[1][1] = 0.9; a.ijk_to_lps[2][2] = 2.0;
  a.ijk_to_lps[0][3] = -10; a.ijk_to_lps[1][3] = 5; a.ijk_to_lps[2][3] = 30;
  vol_mat_copy(b.ijk_to_lps, a.ijk_to_lps);
  b.ijk_to_lps[1][1] = -0.9;
  b.ijk_to_lps[1][3] = 5 + 0.9 * 15;
  for (int k = 0; k < 12; k++)
    for (int j = 0; j < 16; j++)
      for (int i = 0; i < 20; i++) {
        uint8_t l = (uint8_t)((i + 2 * j + 3 * k) % 3);
        a.data[(k * 16 + j) * 20 + i] = l;
        b.data[(k * 16 + (15 - j)) * 20 + i] = l;
      }
  int labels[3] = {1, 2, -1};
  struct aom_result r[3];
  assert_int_equal(aom_compute(&a, &b, labels, 3, r), 0);
  for (int q = 0; q < 3; q++) {
    assert_true(r[q].na > 0);
    assert_true(fabs(r[q].aom - 1.0) < 1e-12);
  }
  /* without the geometry (same matrix) the flip shows */
  vol_mat_copy(b.ijk_to_lps, a.ijk_to_lps);
  assert_int_equal(aom_compute(&a, &b, labels, 1, r), 0);
  assert_true(r[0].aom < 0.9);
  int d2[3] = {20, 20, 20};
  struct mask c, e;
  assert_int_equal(mask_alloc(&c, d2), 0);
  assert_int_equal(mask_alloc(&e, d2), 0);
  for (int k = 5; k < 15; k++)
    for (int j = 5; j < 15; j++)
      for (int i = 5; i < 15; i++) {
        c.data[(k * 20 + j) * 20 + i] = 1;
        e.data[(k * 20 + j) * 20 + i + 1] = 1;
      }
  int one = 1;
  assert_int_equal(aom_compute(&c, &e, &one, 1, r), 0);
  assert_true(fabs(r[0].aom - 0.9) < 1e-12);
  assert_int_equal(r[0].nab, 900);
  mask_free(&a); mask_free(&b); mask_free(&c); mask_free(&e);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(aom_geometry)
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
