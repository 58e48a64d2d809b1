/* Unit tests of worker/volume/gauss.c with known answers: each kernel sums to one with the
 * radius asked for and falls off monotonically, a sigma too large is refused, and a unit impulse
 * smoothed in three dimensions keeps its mass and spreads with the sampled kernel's variance
 * (close to sigma^2), two fused fields smoothed independently. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "gauss.h"
#include "tp_err.h"
#include "vol.h"

static void kernel_sums_to_one(void **st)
{
  (void)st;
  double sig[] = {0.7, 1.42, 3.0, 5.5};
  for (int i = 0; i < 4; i++) {
    struct gauss_kernel k;
    assert_int_equal(gauss_kernel_make(sig[i], 3.0, &k), 0);
    double s = k.w[0];
    for (int t = 1; t <= k.radius; t++) s += 2 * k.w[t];
    assert_true(fabs(s - 1.0) < 1e-6);
    assert_int_equal(k.radius, (int)ceil(3.0 * sig[i]));
    for (int t = 1; t <= k.radius; t++) assert_true(k.w[t] < k.w[t - 1]);
  }
  struct gauss_kernel k;
  assert_int_equal(gauss_kernel_make(100.0, 3.0, &k), TP_EINVAL);
  /* a unit impulse far from the borders keeps its mass and spreads with variance sigma^2 */
  int dim[3] = {41, 37, 33};
  size_t n = vol_nvox3(dim);
  float *f = calloc(n, sizeof *f), *g = calloc(n, sizeof *g);
  assert_non_null(f);
  size_t c = (16 * (size_t)37 + 18) * 41 + 20;
  f[c] = 1.0f;
  g[c] = 1.0f;
  struct gauss_kernel ks[3];
  for (int a = 0; a < 3; a++) assert_int_equal(gauss_kernel_make(2.0, 3.0, &ks[a]), 0);
  float *fs[2] = {f, g};
  assert_int_equal(gauss_smooth(fs, 2, dim, ks, 2), 0);
  double s = 0, vx = 0;
  for (int z = 0; z < 33; z++)
    for (int y = 0; y < 37; y++)
      for (int x = 0; x < 41; x++) {
        double w = f[((size_t)z * 37 + y) * 41 + x];
        s += w;
        vx += w * (x - 20) * (x - 20);
      }
  assert_true(fabs(s - 1.0) < 1e-5);
  double kv = 0; /* the sampled kernel's own variance, close to sigma^2 */
  for (int t = 1; t <= ks[0].radius; t++) kv += 2 * ks[0].w[t] * t * t;
  assert_true(fabs(vx - kv) < 1e-4);
  assert_true(fabs(kv - 4.0) < 0.05);
  assert_memory_equal(f, g, n * sizeof *f); /* fused fields are independent */
  free(f);
  free(g);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(kernel_sums_to_one),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
