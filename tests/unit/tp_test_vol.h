/* tp_test_vol: synthetic volumes with known labels that more than one test of the seg/ stage
 * segments (the clustering and the thresholds are judged on the same mixture). Header-only like
 * tp_test.h; needs the worker's vol.h and <cmocka.h> before it. */
#ifndef TP_TEST_VOL_H
#define TP_TEST_VOL_H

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

#endif
