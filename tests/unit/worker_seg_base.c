/* Unit tests of the baselines and helpers with known answers: K-means / FCM / KFCM centres on a
 * three-class mixture, Otsu and Kapur thresholds, seeded region growing, the AOM of eq. 26
 * through two different geometries, and the mask component helpers of seg.c. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "aom.h"
#include "clus.h"
#include "rgrow.h"
#include "seg.h"
#include "thr.h"
#include "vol.h"
#include "tp_err.h"

static uint64_t rs;
static double urand(void)
{
  rs = rs * 6364136223846793005ULL + 1442695040888963407ULL;
  return ((rs >> 11) + 0.5) / 9007199254740992.0;
}
static double nrand(void) { return sqrt(-2 * log(urand())) * cos(2 * M_PI * urand()); }

/* 40x40x30 volume in three slabs along x (means 50, 120, 180, sd 6); truth labels 1..3 */
static void three_class(struct volume *v, struct mask *t)
{
  int dim[4] = {40, 40, 30, 1};
  assert_int_equal(vol_alloc(v, dim), 0);
  assert_int_equal(mask_alloc(t, dim), 0);
  rs = 99;
  const double mu[3] = {50, 120, 180};
  for (size_t i = 0; i < vol_nvox3(dim); i++) {
    int x = (int)(i % 40), c = x < 10 ? 0 : x < 25 ? 1 : 2;
    t->data[i] = (uint8_t)(c + 1);
    v->data[i] = (float)(mu[c] + 6 * nrand());
  }
}

static void clustering(void **st)
{
  (void)st;
  struct volume v;
  struct mask t;
  three_class(&v, &t);
  enum clus_method ms[3] = {CLUS_KMEANS, CLUS_FCM, CLUS_KFCM};
  for (int q = 0; q < 3; q++) {
    struct clus_params p;
    clus_params_default(&p);
    p.method = ms[q];
    struct mask out;
    struct clus_result r;
    assert_int_equal(clus_segment(&v, NULL, &p, &out, &r, NULL, 0), 0);
    assert_true(fabs(r.centre[0] - 50) < 1.5 && fabs(r.centre[1] - 120) < 1.5 && fabs(r.centre[2] - 180) < 1.5);
    size_t ok = 0;
    for (size_t i = 0; i < vol_nvox3(v.dim); i++) ok += out.data[i] == t.data[i];
    assert_true(ok > 0.999 * vol_nvox3(v.dim));
    mask_free(&out);
  }
  struct clus_params p;
  clus_params_default(&p);
  p.k = 1;
  struct mask out;
  assert_int_equal(clus_segment(&v, NULL, &p, &out, NULL, NULL, 0), TP_EINVAL);
  /* an empty domain is refused */
  struct mask dom;
  assert_int_equal(mask_alloc(&dom, t.dim), 0);
  clus_params_default(&p);
  assert_int_equal(clus_segment(&v, &dom, &p, &out, NULL, NULL, 0), TP_EEMPTY);
  mask_free(&dom);
  mask_free(&t);
  vol_free(&v);
}

static void thresholds(void **st)
{
  (void)st;
  struct volume v;
  struct mask t;
  three_class(&v, &t);
  double th[2];
  assert_int_equal(thr_find(&v, NULL, THR_OTSU, 3, th), 0);
  assert_true(th[0] > 70 && th[0] < 100 && th[1] > 135 && th[1] < 165);
  assert_int_equal(thr_find(&v, NULL, THR_KAPUR, 3, th), 0);
  print_message("kapur %.1f %.1f\n", th[0], th[1]);
  assert_true(th[0] > 50 && th[0] < 120 && th[1] > 120 && th[1] < 180);
  /* two classes: the cut falls in the gap of a bimodal histogram */
  struct mask dom;
  assert_int_equal(mask_alloc(&dom, t.dim), 0);
  for (size_t i = 0; i < vol_nvox3(t.dim); i++) dom.data[i] = t.data[i] != 2;
  {
    struct mask o2;
    assert_int_equal(thr_segment(&v, &dom, THR_OTSU, 2, &o2, th), 0);
    for (size_t i = 0; i < vol_nvox3(t.dim); i++) /* Otsu's cut falls in the empty gap */
      assert_int_equal(o2.data[i], t.data[i] == 1 ? 1 : t.data[i] == 3 ? 2 : 0);
    mask_free(&o2);
  }
  /* a uniform histogram: Kapur's maximum entropy splits it into equal parts */
  for (size_t i = 0; i < vol_nvox3(v.dim); i++) v.data[i] = (float)(i % 256);
  assert_int_equal(thr_find(&v, NULL, THR_KAPUR, 2, th), 0);
  assert_true(fabs(th[0] - 127.5) < 2);
  assert_int_equal(thr_find(&v, NULL, THR_KAPUR, 3, th), 0);
  assert_true(fabs(th[0] - 85) < 2 && fabs(th[1] - 170) < 2);
  mask_free(&dom);
  mask_free(&t);
  vol_free(&v);
}

static void region_growing(void **st)
{
  (void)st;
  int dim[4] = {40, 40, 40, 1};
  struct volume v;
  assert_int_equal(vol_alloc(&v, dim), 0);
  rs = 5;
  size_t n = vol_nvox3(dim), in = 0;
  for (size_t i = 0; i < n; i++) {
    int x = (int)(i % 40), y = (int)(i / 40 % 40), z = (int)(i / 1600);
    int s = (x - 20) * (x - 20) + (y - 20) * (y - 20) + (z - 20) * (z - 20) < 100;
    /* a second bright blob, not connected, must not be reached */
    int s2 = (x - 4) * (x - 4) + (y - 4) * (y - 4) + (z - 4) * (z - 4) < 9;
    in += s;
    v.data[i] = (float)((s || s2 ? 100 : 20) + 8 * nrand());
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

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(clustering),     cmocka_unit_test(thresholds), cmocka_unit_test(region_growing),
    cmocka_unit_test(aom_geometry),   cmocka_unit_test(components),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
