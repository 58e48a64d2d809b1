/* Unit tests of worker/seg/rgrow.c: seeded region growing with local statistics finds a noisy
 * sphere (Dice above 0.95) without reaching a second bright blob it does not touch, and refuses a
 * seed outside the volume; a sphere whose density drifts from 70 to 100 across it (two
 * territories joined by a ramp, as a liver's perfusion territories) is grown in part with the one
 * mean and whole with the adaptive trend, which still stops at the edge to the fat. */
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
  assert_int_equal(rgrow_segment(&v, NULL, seed, &p, &out, NULL, NULL, NULL, NULL, 0), 0);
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
  assert_int_equal(rgrow_segment(&v, NULL, bad, &p, &out, NULL, NULL, NULL, NULL, 0), TP_ESEED);
  vol_free(&v);
}

/* 56^3, 1 mm: fat -100 around a sphere of radius 20 whose density is 70 for x < 22, 100 for
 * x > 30 and linear between (3.75 HU/mm); noise sd 8. The seed in the 100 HU part. */
static void drifting_density(void **st)
{
  (void)st;
  int dim[4] = {56, 56, 56, 1};
  struct volume v;
  assert_int_equal(vol_alloc(&v, dim), 0);
  uint64_t rs = 9;
  size_t n = vol_nvox3(dim), in = 0;
  uint8_t *s = malloc(n);
  assert_non_null(s);
  for (size_t i = 0; i < n; i++) {
    int x = (int)(i % 56), y = (int)(i / 56 % 56), z = (int)(i / 3136);
    s[i] = (x - 28) * (x - 28) + (y - 28) * (y - 28) + (z - 28) * (z - 28) < 400;
    double d = x < 22 ? 70 : x > 30 ? 100 : 70 + 3.75 * (x - 22);
    in += s[i];
    v.data[i] = (float)((s[i] ? d : -100) + 8 * tp_test_nrand(&rs));
  }
  struct rgrow_params p;
  rgrow_params_default(&p);
  int seed[3] = {38, 28, 28};
  for (int adapt = 0; adapt <= 1; adapt++) {
    p.adapt_radius_mm = adapt ? 10 : 0;
    struct mask out;
    double growth = -1;
    assert_int_equal(rgrow_segment(&v, NULL, seed, &p, &out, NULL, NULL, &growth, NULL, 0), 0);
    /* the trend stopped at the edge to the fat: its last pass added (next to) nothing */
    print_message("adapt %d: the last pass added %.4f of the region\n", adapt, growth);
    if (adapt) assert_true(growth >= 0 && growth < 0.01);
    /* judged on the interior, 2 mm and more inside (the box means of the partial-volume rim
     * lie below the band: min_tol 10 against a 170 HU edge) */
    size_t got = 0, ab = 0, lowpart = 0, nlow = 0, core = 0, ncore = 0;
    for (size_t i = 0; i < n; i++) {
      int x = (int)(i % 56), y = (int)(i / 56 % 56), z = (int)(i / 3136);
      int c = (x - 28) * (x - 28) + (y - 28) * (y - 28) + (z - 28) * (z - 28) < 324;
      got += out.data[i];
      ab += out.data[i] && s[i];
      ncore += c;
      core += c && out.data[i];
      nlow += c && x < 22;
      lowpart += out.data[i] && c && x < 22;
    }
    double d = 2.0 * ab / (got + in);
    print_message("adapt %d: dice %.4f, interior %zu of %zu, of the 70 HU part's %zu of %zu, %zu outside\n",
                  adapt, d, core, ncore, lowpart, nlow, got - ab);
    if (adapt) {
      assert_true(core > 0.98 * ncore);
      assert_true(lowpart > 0.98 * nlow);
    } else {
      assert_true(lowpart < 0.05 * nlow); /* the one mean of the 100 HU part stops at the ramp */
    }
    assert_true(got - ab < 0.1 * in); /* the fat is not taken (a partial-volume rim at most) */
    mask_free(&out);
  }
  free(s);
  vol_free(&v);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(region_growing),
    cmocka_unit_test(drifting_density)
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
