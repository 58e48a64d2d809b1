/* tp_test_vol: synthetic volumes with known labels that more than one test of the seg/ stage
 * segments (the clustering and the thresholds are judged on the same mixture, the seeded methods
 * on the same balls), and the scores they are judged by. Header-only like tp_test.h; needs the
 * worker's vol.h and <cmocka.h> before it. */
#ifndef TP_TEST_VOL_H
#define TP_TEST_VOL_H

#include <math.h>
#include <stdint.h>

#include "tp_test.h"
#include "vol.h"

/* 40x40x30 volume in three slabs along x (means 50, 120, 180) with Gaussian noise of sd from the
 * seeded generator; the truth labels 1..3 in t. The caller frees both. */
static inline void tp_test_three_class_sd(struct volume *v, struct mask *t, double sd, uint64_t seed)
{
  int dim[4] = {40, 40, 30, 1};
  assert_int_equal(vol_alloc(v, dim), 0);
  assert_int_equal(mask_alloc(t, dim), 0);
  uint64_t rs = seed;
  const double mu[3] = {50, 120, 180};
  for (size_t i = 0; i < vol_nvox3(dim); i++) {
    int x = (int)(i % 40), c = x < 10 ? 0 : x < 25 ? 1 : 2;
    t->data[i] = (uint8_t)(c + 1);
    v->data[i] = (float)(mu[c] + sd * tp_test_nrand(&rs));
  }
}

/* The clustering's and the thresholds' volume: sd 6 (well separated), seed 99. */
static inline void tp_test_three_class(struct volume *v, struct mask *t) { tp_test_three_class_sd(v, t, 6, 99); }

/* Voxels where a and b (same dims) differ. */
static inline size_t tp_test_wrong(const struct mask *a, const struct mask *b)
{
  size_t n = 0;
  for (size_t i = 0; i < vol_nvox3(a->dim); i++) n += a->data[i] != b->data[i];
  return n;
}

/* The Dice of the non-zero voxels of a against those of the truth t (same dims). */
static inline double tp_test_dice(const struct mask *a, const struct mask *t)
{
  size_t N = vol_nvox3(a->dim), na = 0, nt = 0, both = 0;
  for (size_t i = 0; i < N; i++) {
    na += a->data[i] != 0;
    nt += t->data[i] != 0;
    both += a->data[i] && t->data[i];
  }
  return 2.0 * both / (na + nt);
}

/* The seeded methods' organ: 48^3, 1 mm voxels, a ball of radius 14 (value 100, the truth label
 * 1) centred at (20, 24, 24) on 40, a second, brighter ball (160, radius 6) at (40, 24, 24) beside
 * it that must not be taken, Gaussian noise of sd 20 (generator seed 11). The caller frees both. */
static inline void tp_test_noisy_ball(struct volume *v, struct mask *t)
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

/* A concave organ: 64 x 64 x 24, 1 mm voxels, a C (value 100, truth label 1) in every slice
 * z = 4..19: a bar x = 6..19, y = 8..55 and two arms along x to x = 57, y = 8..21 and 42..55,
 * on 40, noise of sd 10 (generator seed 23). From a seed in the bar (12, 32, 12) the lines to the
 * arms' far halves cross the gap between them, so a star about that point misses them. */
static inline void tp_test_c_shape(struct volume *v, struct mask *t)
{
  int dim[4] = {64, 64, 24, 1};
  assert_int_equal(vol_alloc(v, dim), 0);
  assert_int_equal(mask_alloc(t, dim), 0);
  vol_mat_identity(v->ijk_to_lps);
  uint64_t rs = 23;
  for (int z = 0; z < 24; z++)
    for (int y = 0; y < 64; y++)
      for (int x = 0; x < 64; x++) {
        size_t i = ((size_t)z * 64 + y) * 64 + x;
        int bar = x >= 6 && x <= 19 && y >= 8 && y <= 55;
        int arm = x >= 6 && x <= 57 && ((y >= 8 && y <= 21) || (y >= 42 && y <= 55));
        int in = z >= 4 && z <= 19 && (bar || arm);
        t->data[i] = (uint8_t)in;
        v->data[i] = (float)((in ? 100 : 40) + 10 * tp_test_nrand(&rs));
      }
}

#endif
