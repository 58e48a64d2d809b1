/* Unit tests of the mask component helpers of worker/seg/seg.c that the profiles finish with:
 * small components removed, holes filled, one component kept. The profiles themselves run on the
 * shared data in tests/data. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "seg.h"
#include "tp_err.h"
#include "vol.h"

static void components(void **st)
{
  (void)st;
  int dim[3] = {30, 30, 30};
  struct mask m;
  assert_int_equal(mask_alloc(&m, dim), 0);
  /* a hollow cube (holes inside), a small speck, a big slab */
  for (int k = 2; k < 12; k++)
    for (int j = 2; j < 12; j++)
      for (int i = 2; i < 12; i++)
        m.data[(k * 30 + j) * 30 + i] = (i == 2 || i == 11 || j == 2 || j == 11 || k == 2 || k == 11);
  m.data[(25 * 30 + 25) * 30 + 25] = 1;
  for (int k = 20; k < 24; k++)
    for (int j = 0; j < 30; j++)
      for (int i = 0; i < 14; i++) m.data[(k * 30 + j) * 30 + i] = 1;
  assert_int_equal(seg_remove_small(&m, 5), 1);
  assert_int_equal(m.data[(25 * 30 + 25) * 30 + 25], 0);
  assert_int_equal(seg_fill_holes(&m), 0);
  assert_int_equal(m.data[(6 * 30 + 6) * 30 + 6], 1);
  assert_int_equal(seg_keep_component(&m, (size_t)(6 * 30 + 6) * 30 + 6), 0);
  assert_int_equal(m.data[(21 * 30 + 5) * 30 + 5], 0);
  size_t n = 0;
  for (size_t i = 0; i < 27000; i++) n += m.data[i];
  assert_int_equal(n, 1000);
  mask_free(&m);
}

/* One slice (the ct-bone marrow fill and the body outline work slice by slice): a ring's inside
 * is a hole; a notch open to the slice's edge is not. Before the fix every voxel of a one-slice
 * grid counted as border (z == 0 == n2 - 1) and nothing was filled. */
static void holes_of_one_slice(void **st)
{
  (void)st;
  int dim[3] = {20, 20, 1};
  struct mask m;
  assert_int_equal(mask_alloc(&m, dim), 0);
  for (int j = 3; j <= 12; j++)
    for (int i = 3; i <= 12; i++) m.data[j * 20 + i] = i == 3 || i == 12 || j == 3 || j == 12;
  for (int j = 0; j < 20; j++) m.data[j * 20 + 16] = j >= 2; /* a wall open at j = 0, 1 */
  for (int j = 2; j < 20; j++) m.data[j * 20 + 18] = 1;
  assert_int_equal(seg_fill_holes(&m), 0);
  size_t inside = 0;
  for (int j = 4; j <= 11; j++)
    for (int i = 4; i <= 11; i++) inside += m.data[j * 20 + i];
  assert_int_equal(inside, 64);
  assert_int_equal(m.data[10 * 20 + 17], 0); /* between the walls, open to the edge */
  assert_int_equal(m.data[0 * 20 + 0], 0);
  mask_free(&m);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(components),
    cmocka_unit_test(holes_of_one_slice)
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
