/* Unit tests of organ.c (the ct-organ pipeline): the Euclidean distance transform against brute
 * force on an anisotropic grid, and two organs of the same density joined by a thin bridge - the
 * segmentation seeded in one must not cross into the other, while one organ alone is kept
 * whole; the LBF leaves a vessel's surroundings inside the organ as the region had them; stage 4
 * gives back the partial-volume voxels that are mostly organ at an edge and nothing at a cut
 * neck, and on a 3 mm grid the whole profile is at least region growing's Dice. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "organ.h"
#include "vol.h"
#include "tp_err.h"
#include "tp_test.h"

#define NX 106
#define NY 56
#define NZ 20

static uint64_t rs;

static void edt_brute_force(void **st)
{
  (void)st;
  int dim[3] = {19, 14, 9};
  double sp[3] = {0.8, 1.1, 2.0};
  size_t N = vol_nvox3(dim);
  uint8_t *m = malloc(N);
  float *d2 = malloc(sizeof(float) * N);
  assert_non_null(m);
  assert_non_null(d2);
  rs = 7;
  for (size_t v = 0; v < N; v++) m[v] = tp_test_urand(&rs) < 0.93; /* sparse background */
  assert_int_equal(organ_edt2(m, dim, sp, d2), 0);
  for (size_t v = 0; v < N; v++) {
    int x = (int)(v % dim[0]), y = (int)(v / dim[0] % dim[1]), z = (int)(v / ((size_t)dim[0] * dim[1]));
    double best = 1e300;
    for (size_t u = 0; u < N; u++) {
      if (m[u]) continue;
      int a = (int)(u % dim[0]), b = (int)(u / dim[0] % dim[1]), c = (int)(u / ((size_t)dim[0] * dim[1]));
      double dd = (x - a) * sp[0] * (x - a) * sp[0] + (y - b) * sp[1] * (y - b) * sp[1] +
                  (z - c) * sp[2] * (z - c) * sp[2];
      if (dd < best) best = dd;
    }
    assert_true(fabs(d2[v] - best) <= 1e-4 * (1 + best));
  }
  /* no background at all: every distance is huge */
  memset(m, 1, N);
  assert_int_equal(organ_edt2(m, dim, sp, d2), 0);
  for (size_t v = 0; v < N; v++) assert_true(d2[v] >= 1e29f);
  free(m);
  free(d2);
}

/* 106x56x20 CT-like volume, spacing 0.8 x 0.8 x 2 mm: fat -100 HU around; blob A (ellipsoid,
 * semi-axes 15 x 15 x 16 mm centred at x = 18 mm) and blob B (the same at x = 66 mm; the gap is 18 mm), both 60 HU;
 * with bridge = 1, a rod of the same density, 5 mm wide and 6 mm high (three slices), joins them
 * along x. Noise sd 12 HU. which[v]: 1 in A, 2 in B, 3 in the rod (outside both). */
static void blobs(struct volume *img, uint8_t *which, int bridge)
{
  int dim[4] = {NX, NY, NZ, 1};
  assert_int_equal(vol_alloc(img, dim), 0);
  img->ijk_to_lps[0][0] = 0.8;
  img->ijk_to_lps[1][1] = 0.8;
  img->ijk_to_lps[2][2] = 2.0;
  rs = 12345;
  for (int z = 0; z < dim[2]; z++)
    for (int y = 0; y < dim[1]; y++)
      for (int x = 0; x < dim[0]; x++) {
        size_t v = ((size_t)z * dim[1] + y) * dim[0] + x;
        double px = x * 0.8, py = y * 0.8 - 22, pz = z * 2.0 - 20;
        double a = ((px - 18) * (px - 18) + py * py) / 225 + pz * pz / 256;
        double b = ((px - 66) * (px - 66) + py * py) / 225 + pz * pz / 256;
        int rod = bridge && px > 18 && px < 66 && fabs(py) <= 2.5 && fabs(pz) <= 3;
        which[v] = a <= 1 ? 1 : b <= 1 ? 2 : rod ? 3 : 0;
        img->data[v] = (float)((which[v] ? 60.0 : -100.0) + 12 * tp_test_nrand(&rs));
      }
}

static void run_blobs(int bridge, int refine)
{
  struct volume img;
  size_t N = (size_t)NX * NY * NZ;
  uint8_t *which = malloc(N);
  assert_non_null(which);
  blobs(&img, which, bridge);
  struct organ_params p;
  organ_params_default(&p);
  p.refine = refine;
  p.rg.min_tol = 80; /* accept local means down to the organ/fat midpoint (-20 HU) */
  p.lbf.max_iter = 60;
  int seed[3] = {22, 27, 10}; /* (17.6, -0.4, 0) mm: the middle of A */
  struct mask out;
  struct organ_stats st;
  char err[200] = "";
  p.min_mean = -30; /* the organ is denser than fat (the profile's bound) */
  assert_int_equal(organ_segment(&img, seed, &p, &out, &st, err, sizeof err), 0);
  assert_int_equal(out.dim[0], NX);
  assert_int_equal(out.dim[2], NZ);
  size_t inA = 0, nA = 0, inB = 0, inRod = 0, nRod = 0, other = 0, far_rod = 0;
  for (size_t v = 0; v < N; v++) {
    int x = (int)(v % NX);
    nA += which[v] == 1;
    nRod += which[v] == 3;
    if (!out.data[v]) continue;
    inA += which[v] == 1;
    inB += which[v] == 2;
    inRod += which[v] == 3;
    other += which[v] == 0;
    far_rod += which[v] == 3 && x * 0.8 > 42; /* past the gap's middle */
  }
  print_message("grown %lld opened %lld r %.2f drop %.3f depth %.2f inA %zu/%zu inB %zu rod %zu/%zu other %zu\n", st.grown_voxels, st.opened_voxels, st.open_mm, st.leak_drop, st.seed_depth_mm, inA, nA, inB, inRod, nRod, other);
  if (bridge) {
    /* the growing itself crosses (same density): the scan must have cut a neck */
    assert_true(st.grown_voxels > (long long)(1.8 * nA));
    assert_true(st.leak_drop >= p.leak_drop);
    assert_true(st.open_mm > p.open_min_mm);
  } else {
    assert_true(st.leak_drop == 0);
  }
  assert_int_equal(inB, 0);
  assert_int_equal(far_rod, 0);
  assert_true(inRod <= nRod / 2); /* a stub of at most the opening radius may stay */
  assert_true(inA >= 0.90 * nA);
  /* region growing alone keeps the partial-volume rim (local means down to -20 HU, one voxel
   * of fat all around); the LBF takes it off */
  assert_true(other <= (refine ? 0.02 : 0.8) * nA);
  assert_int_equal(refine, st.lbf_ran);
  mask_free(&out);
  vol_free(&img);
  free(which);
}

static void bridge_not_crossed_region(void **st) { (void)st; run_blobs(1, 0); }
static void bridge_not_crossed_lbf(void **st) { (void)st; run_blobs(1, 1); }
static void single_blob_kept(void **st) { (void)st; run_blobs(0, 1); }

/* blob A alone with a vessel: a rod of 200 HU, radius 3 mm, along z through A's centre (a hole
 * of every slice's cross-section, open at both ends). Region growing stops short of it (its local
 * means are far above A's); the LBF refines the organ's outline only: the region's voxels around
 * the vessel, 7 mm and more inside that outline (beyond the 5 mm band), are kept as stage 2 left
 * them, where a band about the region's own boundary took the rim around the vessel off. */
static void vessel_rim_kept(void **st)
{
  (void)st;
  struct volume img;
  size_t N = (size_t)NX * NY * NZ;
  uint8_t *which = malloc(N);
  assert_non_null(which);
  blobs(&img, which, 0);
  rs = 777;
  for (int z = 0; z < NZ; z++)
    for (int y = 0; y < NY; y++)
      for (int x = 0; x < NX; x++) {
        size_t v = ((size_t)z * NY + y) * NX + x;
        double px = x * 0.8, py = y * 0.8 - 22;
        if ((px - 18) * (px - 18) + py * py <= 3.0 * 3.0) {
          which[v] = 4;
          img.data[v] = (float)(200.0 + 12 * tp_test_nrand(&rs));
        }
      }
  struct organ_params p;
  organ_params_default(&p);
  p.lbf.max_iter = 60;
  p.min_mean = -30;
  int seed[3] = {22, 39, 10}; /* (17.6, 9.2, 0) mm: in A, 9 mm beside the vessel */
  struct mask r0, r1;
  struct organ_stats s0, s1;
  char err[200] = "";
  p.refine = 0;
  assert_int_equal(organ_segment(&img, seed, &p, &r0, &s0, err, sizeof err), 0);
  p.refine = 1;
  assert_int_equal(organ_segment(&img, seed, &p, &r1, &s1, err, sizeof err), 0);
  assert_int_equal(s1.lbf_ran, 1);
  size_t near = 0, taken = 0, vessel = 0, vessel0 = 0, nV = 0, inA = 0, nA = 0;
  for (size_t v = 0; v < N; v++) {
    int x = (int)(v % NX), y = (int)(v / NX % NY), z = (int)(v / ((size_t)NX * NY));
    double px = x * 0.8, py = y * 0.8 - 22, pz = z * 2.0 - 20;
    nA += which[v] == 1;
    inA += which[v] == 1 && r1.data[v];
    vessel += which[v] == 4 && r1.data[v];
    vessel0 += which[v] == 4 && r0.data[v];
    nV += which[v] == 4 && fabs(pz) < 16;
    if (fabs(pz) <= 6 && (px - 18) * (px - 18) + py * py <= 6.0 * 6.0 && r0.data[v]) {
      near++;
      taken += !r1.data[v];
    }
  }
  print_message("around the vessel: %zu region voxels, %zu taken by the LBF; vessel voxels kept %zu (region %zu of %zu); A %zu/%zu\n",
                near, taken, vessel, vessel0, nV, inA, nA);
  assert_true(near > 100);      /* the region reaches round the vessel */
  assert_int_equal(taken, 0);
  assert_true(vessel0 <= nV / 10); /* the region stops short of the vessel (its rim's partial volume aside) */
  assert_true(vessel <= vessel0);
  assert_true(inA >= 0.85 * nA);
  mask_free(&r0);
  mask_free(&r1);
  vol_free(&img);
  free(which);
}

static void opening_primitive(void **st)
{
  (void)st;
  /* a 21x21x21 cube of 1 mm voxels with a 1-voxel rod sticking out: the opening at r = 1.5 keeps
   * the cube (its corners rounded at most) and drops the rod */
  int dim[3] = {40, 25, 25};
  double sp[3] = {1, 1, 1};
  size_t N = vol_nvox3(dim);
  uint8_t *m = calloc(N, 1), *o = calloc(N, 1);
  assert_non_null(m);
  assert_non_null(o);
  for (int z = 2; z < 23; z++)
    for (int y = 2; y < 23; y++)
      for (int x = 2; x < 23; x++) m[((size_t)z * 25 + y) * 40 + x] = 1;
  for (int x = 23; x < 38; x++) m[((size_t)12 * 25 + 12) * 40 + x] = 1;
  size_t s = ((size_t)12 * 25 + 12) * 40 + 12;
  long long n = organ_open(m, dim, sp, 1.5, s, o);
  assert_true(n > 0.97 * 21 * 21 * 21 && n <= 21 * 21 * 21);
  for (int x = 24; x < 38; x++) assert_int_equal(o[((size_t)12 * 25 + 12) * 40 + x], 0);
  /* the seed not deeper than r: nothing */
  size_t edge = ((size_t)12 * 25 + 12) * 40 + 2;
  assert_int_equal(organ_open(m, dim, sp, 1.5, edge, o), 0);
  free(m);
  free(o);
}

/* stage 4 alone on a slab along x, 3 mm voxels: x 0-2 a same-density neighbour (60 HU) that
 * region growing took and stage 2 cut off, x 3-14 organ (60 HU), x 15 partial volume 0.7
 * (12 HU), x 16 partial volume 0.3 (-52 HU), x >= 17 fat (-100 HU), refused by region growing.
 * The region holds x 3-16; the "LBF" took x 3-4 and 15-16 off. With a 10 HU margin x 15 goes back
 * (above the midpoint of the organ's and the fat's fits), x 16 does not (32 HU below it at first,
 * 20 HU once x 15 is back); with only the fat as outside, x 3-4 are not judged (no outside voxel in
 * their box). With a 40 HU margin x 16 goes back too. With the outside as organ_segment takes it
 * (everything outside the region, the cut-off neighbour too) x 3-4 go back: at the same density
 * on both sides nothing supports their removal. */
/* a 24 x 8 x 6 grid of 3 mm voxels for the stage 4 and 5 primitives: the image, stage 2's region,
 * the outside, the result and a domain (all zero) */
struct slab {
  int dim[3];
  double sp[3];
  size_t n;
  float *I;
  uint8_t *reg, *out, *res, *dom;
};

static void slab_alloc(struct slab *s)
{
  *s = (struct slab){.dim = {24, 8, 6}, .sp = {3, 3, 3}};
  s->n = vol_nvox3(s->dim);
  s->I = malloc(sizeof(float) * s->n);
  s->reg = malloc(s->n);
  s->out = malloc(s->n);
  s->res = malloc(s->n);
  s->dom = calloc(s->n, 1);
  assert_non_null(s->I);
  assert_non_null(s->reg);
  assert_non_null(s->out);
  assert_non_null(s->res);
  assert_non_null(s->dom);
}

static void slab_free(struct slab *s)
{
  free(s->I);
  free(s->reg);
  free(s->out);
  free(s->res);
  free(s->dom);
}

static void pv_restore_slab(void **st)
{
  (void)st;
  struct slab sl;
  slab_alloc(&sl);
  for (size_t v = 0; v < sl.n; v++) {
    int x = (int)(v % sl.dim[0]);
    sl.I[v] = x <= 14 ? 60.0f : x == 15 ? 12.0f : x == 16 ? -52.0f : -100.0f;
    sl.reg[v] = x >= 3 && x <= 16;
    sl.out[v] = x >= 17;
    sl.res[v] = x >= 5 && x <= 14;
  }
  long long k = organ_pv_restore(sl.I, sl.reg, sl.out, NULL, sl.res, sl.dim, sl.sp, 6.0, 10.0);
  assert_int_equal(k, (long long)sl.dim[1] * sl.dim[2]);
  for (size_t v = 0; v < sl.n; v++) {
    int x = (int)(v % sl.dim[0]);
    assert_int_equal(sl.res[v], (x >= 5 && x <= 15));
  }
  k = organ_pv_restore(sl.I, sl.reg, sl.out, NULL, sl.res, sl.dim, sl.sp, 6.0, 40.0);
  assert_int_equal(k, (long long)sl.dim[1] * sl.dim[2]);
  for (size_t v = 0; v < sl.n; v++) {
    int x = (int)(v % sl.dim[0]);
    assert_int_equal(sl.res[v], (x >= 5 && x <= 16));
  }
  for (size_t v = 0; v < sl.n; v++) {
    int x = (int)(v % sl.dim[0]);
    sl.out[v] = !sl.reg[v];
    sl.res[v] = x >= 5 && x <= 14;
  }
  k = organ_pv_restore(sl.I, sl.reg, sl.out, NULL, sl.res, sl.dim, sl.sp, 6.0, 10.0);
  assert_int_equal(k, 3LL * sl.dim[1] * sl.dim[2]);
  for (size_t v = 0; v < sl.n; v++) {
    int x = (int)(v % sl.dim[0]);
    assert_int_equal(sl.res[v], (x >= 3 && x <= 15));
  }
  /* outside the domain nothing is judged */
  for (size_t v = 0; v < sl.n; v++) {
    int x = (int)(v % sl.dim[0]);
    sl.res[v] = x >= 5 && x <= 14;
  }
  assert_int_equal(organ_pv_restore(sl.I, sl.reg, sl.out, sl.dom, sl.res, sl.dim, sl.sp, 6.0, 40.0), 0);
  slab_free(&sl);
}

/* stage 5 on a slab: organ (90 HU) up to x = 14, the partial-volume layer x = 15 (40 HU: 3/4
 * organ against fat) and x = 16 (-40 HU: 1/3), fat beyond; region growing stopped at x = 14 */
static void pv_add_slab(void **st)
{
  (void)st;
  struct slab sl;
  slab_alloc(&sl);
  for (size_t v = 0; v < sl.n; v++) {
    int x = (int)(v % sl.dim[0]);
    sl.I[v] = x <= 14 ? 90.0f : x == 15 ? 40.0f : x == 16 ? -40.0f : -100.0f;
    sl.reg[v] = x >= 3 && x <= 14;
    sl.out[v] = !sl.reg[v];
    sl.res[v] = sl.reg[v];
  }
  int all[3] = {1, 1, 1}, across[3] = {0, 1, 1};
  /* the band about the organ's mean (90 +- 60 HU) holds the 40 HU layer; the fits at x = 15:
   * organ 90, outside (40 - 40 - 100) / 3 = -33, midpoint 28.5: the layer is added, x = 16 is
   * not (one layer), nor the fat left of the slab (x = 2: beyond the midpoint on the fat's side) */
  long long k = organ_pv_add(sl.I, sl.reg, sl.out, NULL, sl.res, sl.dim, sl.sp, 6.0, 10.0, 3.5, 60.0, all);
  assert_int_equal(k, (long long)(sl.dim[1] - 2) * (sl.dim[2] - 2));
  for (size_t v = 0; v < sl.n; v++) {
    int x = (int)(v % sl.dim[0]), y = (int)(v / sl.dim[0] % sl.dim[1]), z = (int)(v / ((size_t)sl.dim[0] * sl.dim[1]));
    int border = y == 0 || y == sl.dim[1] - 1 || z == 0 || z == sl.dim[2] - 1;
    assert_int_equal(sl.res[v], (x >= 3 && x <= 14) || (x == 15 && !border));
  }
  /* a band that does not hold 40 HU, a margin the layer does not clear, a layer across the
   * axis the box has no width along, or outside the domain: nothing */
  for (size_t v = 0; v < sl.n; v++) sl.res[v] = sl.reg[v];
  assert_int_equal(organ_pv_add(sl.I, sl.reg, sl.out, NULL, sl.res, sl.dim, sl.sp, 6.0, 10.0, 3.5, 40.0, all), 0);
  assert_int_equal(organ_pv_add(sl.I, sl.reg, sl.out, NULL, sl.res, sl.dim, sl.sp, 6.0, 12.0, 3.5, 60.0, all), 0);
  assert_int_equal(organ_pv_add(sl.I, sl.reg, sl.out, NULL, sl.res, sl.dim, sl.sp, 6.0, 10.0, 3.5, 60.0, across), 0);
  assert_int_equal(organ_pv_add(sl.I, sl.reg, sl.out, sl.dom, sl.res, sl.dim, sl.sp, 6.0, 10.0, 3.5, 60.0, all), 0);
  for (size_t v = 0; v < sl.n; v++) assert_int_equal(sl.res[v], sl.reg[v]);
  /* a neighbour of nearly the organ's density (80 HU) and a noisy voxel layer (95 HU) against
   * it: the fits at x = 15 are 90 and (95 + 80 + 80) / 3 = 85, the layer 7.5 HU beyond their
   * midpoint clears a 3 HU margin, but the fits are closer than twice it: nothing; with a 2 HU
   * margin the layer goes in */
  for (size_t v = 0; v < sl.n; v++) {
    int x = (int)(v % sl.dim[0]);
    sl.I[v] = x <= 14 ? 90.0f : x == 15 ? 95.0f : 80.0f;
  }
  assert_int_equal(organ_pv_add(sl.I, sl.reg, sl.out, NULL, sl.res, sl.dim, sl.sp, 6.0, 3.0, 3.5, 60.0, all), 0);
  assert_int_equal(organ_pv_add(sl.I, sl.reg, sl.out, NULL, sl.res, sl.dim, sl.sp, 6.0, 2.0, 3.5, 60.0, all), (long long)(sl.dim[1] - 2) * (sl.dim[2] - 2));
  slab_free(&sl);
}

/* the whole profile on a 3 mm grid where a voxel is the partial-volume layer: an ellipsoid
 * (semi-axes 33 x 27 x 24 mm, 90 HU) in fat (-100 HU) against a neighbour of nearly its density
 * (72 HU, the half-space 20 mm right of its centre: a low-contrast contact like the liver's with
 * the diaphragm), each voxel the mean of 4 x 4 x 4 subsamples, noise sd 10 HU; truth: the organ's
 * fraction >= 1/2. ct-organ (stage 4 on) is at least region growing's Dice and at least the LBF's
 * alone (stage 4 off). */
static void coarse_grid_not_below_region(void **st)
{
  (void)st;
  struct volume img;
  int dim[4] = {32, 28, 26, 1};
  assert_int_equal(vol_alloc(&img, dim), 0);
  for (int a = 0; a < 3; a++) img.ijk_to_lps[a][a] = 3.0;
  size_t N = vol_nvox3(dim);
  uint8_t *truth = malloc(N);
  assert_non_null(truth);
  rs = 4242;
  for (int z = 0; z < dim[2]; z++)
    for (int y = 0; y < dim[1]; y++)
      for (int x = 0; x < dim[0]; x++) {
        int in = 0, nb = 0;
        for (int c = 0; c < 4; c++)
          for (int b = 0; b < 4; b++)
            for (int a = 0; a < 4; a++) {
              double px = (x + (a + 0.5) / 4 - 0.5) * 3 - 48.7, py = (y + (b + 0.5) / 4 - 0.5) * 3 - 41.3;
              double pz = (z + (c + 0.5) / 4 - 0.5) * 3 - 38.2;
              int o = px * px / (33.0 * 33) + py * py / (27.0 * 27) + pz * pz / (24.0 * 24) <= 1;
              in += o;
              nb += !o && px > 20;
            }
        double f = in / 64.0, g = nb / 64.0;
        size_t v = ((size_t)z * dim[1] + y) * dim[0] + x;
        truth[v] = f >= 0.5;
        img.data[v] = (float)(f * 90 + g * 45 + (1 - f - g) * -100 + 10 * tp_test_nrand(&rs));
      }
  struct organ_params p;
  organ_params_default(&p);
  p.min_mean = -30;
  int seed[3] = {14, 14, 13};
  double dice[4];
  long long restored = 0, added = 0;
  uint8_t *prev = malloc(N);
  assert_non_null(prev);
  size_t wrong = 0, fat = 0;
  for (int run = 0; run < 4; run++) { /* region, LBF alone, LBF + stage 4, + stage 5 */
    struct mask out;
    struct organ_stats os;
    char err[200] = "";
    p.refine = run > 0;
    p.pv_restore = run >= 2;
    p.pv_add = run == 3;
    assert_int_equal(organ_segment(&img, seed, &p, &out, &os, err, sizeof err), 0);
    size_t tp = 0, n = 0, t = 0;
    for (size_t v = 0; v < N; v++) {
      tp += out.data[v] && truth[v];
      n += out.data[v] != 0;
      t += truth[v];
      if (run == 3 && out.data[v] && !prev[v]) {
        wrong += !truth[v];
        fat += img.data[v] < 0; /* nearer the fat than the organ */
      }
    }
    memcpy(prev, out.data, N);
    dice[run] = 2.0 * tp / (double)(n + t);
    if (run == 2) restored = os.pv_restored;
    if (run == 3) added = os.pv_added;
    print_message("run %d: Dice %.4f (%zu voxels, truth %zu), LBF took %lld, stage 4 gave back %lld, stage 5 added %lld\n",
                  run, dice[run], n, t, os.lbf_removed, os.pv_restored, os.pv_added);
    mask_free(&out);
  }
  print_message("stage 5: %zu of %lld added outside the truth, %zu darker than 0 HU\n", wrong, added, fat);
  assert_true(dice[2] >= dice[0]);
  assert_true(dice[2] >= dice[1]);
  assert_true(restored > 0);
  /* region growing's local mean refuses the partial-volume layer beyond its outline (the box
   * straddles the fat); stage 5 adds the voxels of it that are more organ than fat */
  assert_true(added > 0);
  assert_true(dice[3] > dice[2]);
  assert_true(wrong <= (size_t)added / 10);
  assert_int_equal(fat, 0);
  free(prev);
  vol_free(&img);
  free(truth);
}

static void bad_input(void **st)
{
  (void)st;
  struct volume img;
  int dim[4] = {10, 10, 10, 1};
  assert_int_equal(vol_alloc(&img, dim), 0);
  struct organ_params p;
  organ_params_default(&p);
  struct mask out;
  int seed[3] = {10, 0, 0};
  assert_int_equal(organ_segment(&img, seed, &p, &out, NULL, NULL, 0), TP_ESEED);
  seed[0] = 5;
  p.open_step_mm = 0;
  assert_int_equal(organ_segment(&img, seed, &p, &out, NULL, NULL, 0), TP_EINVAL);
  vol_free(&img);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(edt_brute_force),
      cmocka_unit_test(opening_primitive),
      cmocka_unit_test(bridge_not_crossed_region),
      cmocka_unit_test(bridge_not_crossed_lbf),
      cmocka_unit_test(single_blob_kept),
      cmocka_unit_test(vessel_rim_kept),
      cmocka_unit_test(pv_restore_slab),
      cmocka_unit_test(pv_add_slab),
      cmocka_unit_test(coarse_grid_not_below_region),
      cmocka_unit_test(bad_input),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
