/* Unit tests of worker/seg/wshed.c: the marker-controlled watershed recovers a noisy sphere from
 * a seed (Dice > 0.9 against the truth), the same twice; a seed outside the grid is refused. */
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

/* 48^3 volume, 1 mm voxels: a sphere of radius 14 (value 100) off centre on 40 (noise sd 20),
 * and a second, brighter sphere (160) beside it that must not be taken */
static void noisy_sphere(struct volume *v, struct mask *t)
{
  int dim[4] = {48, 48, 48, 1};
  assert_int_equal(vol_alloc(v, dim), 0);
  assert_int_equal(mask_alloc(t, dim), 0);
  vol_mat_identity(v->ijk_to_lps);
  uint64_t rs = 11;
  for (int z = 0; z < 48; z++)
    for (int y = 0; y < 48; y++)
      for (int x = 0; x < 48; x++) {
        size_t i = ((size_t)z * 48 + y) * 48 + x;
        double r1 = sqrt((x - 20.0) * (x - 20) + (y - 24.0) * (y - 24) + (z - 24.0) * (z - 24));
        double r2 = sqrt((x - 40.0) * (x - 40) + (y - 24.0) * (y - 24) + (z - 24.0) * (z - 24));
        int in = r1 <= 14;
        t->data[i] = (uint8_t)in;
        double mu = in ? 100 : r2 <= 6 ? 160 : 40;
        v->data[i] = (float)(mu + 20 * tp_test_nrand(&rs));
      }
}

static void sphere_from_seed(void **st)
{
  (void)st;
  struct volume v;
  struct mask t, a, b;
  noisy_sphere(&v, &t);
  struct wshed_params p;
  wshed_params_default(&p);
  struct wshed_stats s;
  int seed[3] = {20, 24, 24};
  assert_int_equal(wshed_segment(&v, seed, &p, &a, &s, NULL, 0), 0);
  size_t N = vol_nvox3(v.dim), na = 0, nt = 0, both = 0;
  for (size_t i = 0; i < N; i++) {
    na += a.data[i] != 0;
    nt += t.data[i] != 0;
    both += a.data[i] && t.data[i];
  }
  double dice = 2.0 * both / (na + nt);
  print_message("dice %.4f (%zu voxels, truth %zu), seed mean %.1f sd %.1f\n", dice, na, nt, s.seed_mean, s.seed_sd);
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
