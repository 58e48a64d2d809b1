/* needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this program without it) */
/* Unit tests of remesh.c: marching-tetrahedra surfaces of synthetic shapes (sphere, torus, a
 * hollow ball) and of the shared real masks (CT liver and spleen, MR white matter, a phantom's
 * grey matter; blocks of them where the whole would take minutes) remeshed to a target edge
 * length; each result must pass the full surf_check (closed manifold, outward, no
 * self-intersection), keep its topology, stay within 0.5 voxel (symmetric Hausdorff,
 * sloc_hausdorff) of the input, have far fewer triangles and no thin ones, and no two adjacent
 * faces meeting at an angle below min(30 degrees, the input's smallest): a thin ridge on which
 * unconstrained remeshing folds to about 1 degree checks that the fold guard is what holds it.
 * The reported distance (dist_max) must equal sloc_hausdorff's and have measured at most 1 % of
 * the samples (dist_measured; a search of every sample measures them all). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>

#include "mc.h"
#include "nii.h"
#include "remesh.h"
#include "sloc.h"
#include "surf.h"
#include "tp_err.h"
#include "tp_test.h"

static double now(void)
{
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + t.tv_nsec * 1e-9;
}

static double min_tri_angle(const struct surface *s)
{
  double m = 180;
  for (int t = 0; t < s->nt; t++)
    for (int i = 0; i < 3; i++) {
      const double *p = s->xyz + 3 * s->tri[3 * t + i], *q = s->xyz + 3 * s->tri[3 * t + (i + 1) % 3],
                   *r = s->xyz + 3 * s->tri[3 * t + (i + 2) % 3];
      double u[3], w[3];
      for (int k = 0; k < 3; k++) u[k] = q[k] - p[k], w[k] = r[k] - p[k];
      double c = (u[0] * w[0] + u[1] * w[1] + u[2] * w[2]) /
                 sqrt((u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]));
      double a = acos(fmax(-1, fmin(1, c))) * 180 / M_PI;
      if (a < m) m = a;
    }
  return m;
}

/* mc -> remesh (min_fold as given, < 0: the default) -> checks; voxel = smallest spacing; returns
 * the result's smallest adjacent-face angle */
static double run_fold(const char *name, const struct mask *m, int label, double edge, double voxel,
                       double min_fold)
{
  char err[300];
  struct surface mc, out;
  struct surf_report r0, r1;
  double t0 = now();
  assert_int_equal(mc_extract(m, label, &mc, err, sizeof err), 0);
  double t1 = now();
  assert_int_equal(surf_check(&mc, &r0, err, sizeof err), 0);
  struct remesh_opts o;
  struct remesh_stats st;
  remesh_opts_default(&o);
  o.edge = edge;
  o.max_dist = 0.45 * voxel;
  if (min_fold >= 0) o.min_fold = min_fold;
  if (min_fold == 0) o.thin = 0; /* the passes alone, unguarded: the cleanup also cuts a knife edge's ears */
  double t2 = now();
  int rc = remesh_surface(&mc, &o, &out, &st, err, sizeof err);
  double t3 = now();
  if (rc) fprintf(stderr, "%s\n", err);
  assert_int_equal(rc, 0);
  rc = surf_check(&out, &r1, err, sizeof err);
  double hd = -1, h1 = -1, h2 = -1;
  assert_int_equal(sloc_hausdorff1(&out, &mc, &h1), 0);
  assert_int_equal(sloc_hausdorff1(&mc, &out, &h2), 0);
  assert_int_equal(sloc_hausdorff(&out, &mc, &hd), 0);
  assert_true(hd == fmax(h1, h2));
  /* the report's figure is that distance, and it measured a handful of the 7 samples per
   * triangle of both surfaces (the others within the maximum so far) */
  assert_true(st.dist_max == hd);
  printf("%-16s distance report: %ld of %d samples measured\n", name, st.dist_measured, 7 * (mc.nt + out.nt));
  assert_true(st.dist_measured >= 1 && st.dist_measured <= 7L * (mc.nt + out.nt) / 100);
  printf("%-16s mc %7d tri (%.2f s) -> remesh %7d tri (%.2f s; %ld splits %ld collapses %ld flips "
         "%ld moves %ld refused); min angle %.1f -> %.1f deg; Hausdorff %.3f mm = %.2f voxel "
         "(out->mc %.3f, mc->out %.3f); volume %.0f -> %.0f mm3; adjacent-face angle %.1f -> "
         "%.1f deg (guard %.0f); %s\n",
         name, mc.nt, t1 - t0, out.nt, t3 - t2, st.splits, st.collapses, st.flips, st.moves,
         st.refused, min_tri_angle(&mc), st.min_angle, hd, hd / voxel, h1, h2, r0.volume,
         r1.volume, st.min_fold_in, st.min_fold, o.min_fold, rc ? err : "ok");
  assert_int_equal(rc, 0);
  assert_int_equal(r1.self_intersections, 0);
  assert_int_equal(r1.components, r0.components);
  assert_int_equal(r1.genus, r0.genus);
  assert_true(hd <= 0.5 * voxel);
  assert_true(st.min_angle >= 10.0);
  assert_true(fabs(st.min_angle - min_tri_angle(&out)) < 1e-9);
  assert_true(out.nt < mc.nt / 2);
  /* the volume can move by at most the area times the distance bound */
  assert_true(fabs(r1.volume - r0.volume) <= r0.area * 0.5 * voxel);
  /* the fold guarantee, and the stats agree with the public measure */
  assert_true(st.min_fold_in == remesh_min_fold_angle(&mc));
  assert_true(st.min_fold == remesh_min_fold_angle(&out));
  assert_true(st.min_fold_in > 0 && st.min_fold > 0);
  if (o.min_fold > 0) assert_true(st.min_fold >= fmin(o.min_fold, st.min_fold_in) - 1e-9);
  double f = st.min_fold;
  surface_free(&mc);
  surface_free(&out);
  return f;
}

static void run(const char *name, const struct mask *m, int label, double edge, double voxel)
{
  run_fold(name, m, label, edge, voxel, -1);
}

/* remesh_min_fold_angle on known shapes: a cube's edges are 90 degrees, a regular tetrahedron's
 * acos(1/3); a roof folded to 10 degrees; a surface that is not closed gives -1 */
static void test_fold_measure(void **state)
{
  (void)state;
  double cube_xyz[] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1, 1, 1, 1, 0, 1, 1};
  int cube_tri[] = {0, 2, 1, 0, 3, 2, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4,
                    1, 2, 6, 1, 6, 5, 2, 3, 7, 2, 7, 6, 3, 0, 4, 3, 4, 7};
  struct surface c = {.xyz = cube_xyz, .nv = 8, .tri = cube_tri, .nt = 12};
  assert_true(fabs(remesh_min_fold_angle(&c) - 90) < 1e-9);
  double tet_xyz[] = {1, 1, 1, 1, -1, -1, -1, 1, -1, -1, -1, 1};
  int tet_tri[] = {0, 1, 2, 0, 3, 1, 0, 2, 3, 1, 3, 2};
  struct surface t = {.xyz = tet_xyz, .nv = 4, .tri = tet_tri, .nt = 4};
  assert_true(fabs(remesh_min_fold_angle(&t) - acos(1.0 / 3) * 180 / M_PI) < 1e-9);
  /* a thin wedge: two long faces at 10 degrees on edge 0-1, closed by two end caps */
  double h = tan(5 * M_PI / 180);
  double w_xyz[] = {0, 0, 0, 0, 0, 1, 1, h, 0, 1, h, 1, 1, -h, 0, 1, -h, 1};
  int w_tri[] = {0, 2, 1, 1, 2, 3, 0, 1, 4, 1, 5, 4, 2, 4, 3, 3, 4, 5, 0, 4, 2, 1, 3, 5};
  struct surface w = {.xyz = w_xyz, .nv = 6, .tri = w_tri, .nt = 8};
  assert_true(fabs(remesh_min_fold_angle(&w) - 10) < 1e-6);
  struct surface open = {.xyz = tet_xyz, .nv = 4, .tri = tet_tri, .nt = 3};
  assert_true(remesh_min_fold_angle(&open) == -1);
}

/* A fin two voxels thick and nine high on a base block: its top's 90-degree edges are where
 * remeshing to 4 voxels, unguarded (min_fold 0), collapses and smooths the fin into a knife edge
 * (about 1 degree here). With the default guard every adjacent-face angle stays >= 30 degrees,
 * and every other guarantee holds (run_fold's checks). */
static void test_thin_ridge(void **state)
{
  (void)state;
  struct mask m;
  int dim[3] = {24, 24, 20};
  assert_int_equal(mask_alloc(&m, dim), 0);
  for (int k = 0; k < 20; k++)
    for (int j = 0; j < 24; j++)
      for (int i = 0; i < 24; i++) {
        int base = i >= 3 && i < 21 && j >= 3 && j < 21 && k >= 3 && k < 8;
        int fin = i >= 12 && i < 14 && j >= 5 && j < 19 && k >= 8 && k < 17;
        m.data[i + 24 * (j + 24 * k)] = (uint8_t)(base || fin);
      }
  double loose = run_fold("ridge unguarded", &m, 1, 4.0, 1.0, 0);
  double held = run_fold("ridge guarded", &m, 1, 4.0, 1.0, -1);
  assert_true(loose < 30); /* the input does fold without the guard */
  assert_true(held >= 30);
  mask_free(&m);
}

static void test_synthetic(void **state)
{
  (void)state;
  struct mask m;
  int dim[3] = {36, 36, 24};
  assert_int_equal(mask_alloc(&m, dim), 0);
  for (int k = 0; k < 24; k++)
    for (int j = 0; j < 36; j++)
      for (int i = 0; i < 36; i++) {
        double x = i - 17.5, y = j - 17.5, z = k - 11.5;
        double q = sqrt(x * x + y * y) - 11;
        uint8_t v = 0;
        if (q * q + z * z <= 16) v = 1;                    /* torus */
        double d = x * x + y * y + z * z;
        if (d <= 25 && d > 4) v = 2;                        /* hollow ball in its hole */
        m.data[i + 36 * (j + 36 * k)] = v;
      }
  run("torus", &m, 1, 1.2, 1.0);
  run("hollow ball", &m, 2, 1.0, 1.0);
  /* anisotropic voxels */
  m.ijk_to_lps[2][2] = 2.5;
  m.ijk_to_lps[0][0] = -0.8;
  run("torus 0.8x1x2.5", &m, 1, 1.6, 0.8);
  mask_free(&m);
}

/* the block [lo, lo + n) of a mask, geometry adjusted (voxels outside the mask are background) */
static void crop(const struct mask *m, const int lo[3], const int n[3], struct mask *out)
{
  assert_int_equal(mask_alloc(out, n), 0);
  for (int k = 0; k < n[2]; k++)
    for (int j = 0; j < n[1]; j++)
      for (int i = 0; i < n[0]; i++) {
        int x = lo[0] + i, y = lo[1] + j, z = lo[2] + k;
        if (x < 0 || y < 0 || z < 0 || x >= m->dim[0] || y >= m->dim[1] || z >= m->dim[2]) continue;
        out->data[i + (size_t)n[0] * (j + (size_t)n[1] * k)] =
            m->data[x + (size_t)m->dim[0] * (y + (size_t)m->dim[1] * z)];
      }
  vol_mat_copy(out->ijk_to_lps, m->ijk_to_lps);
  double o[3] = {lo[0], lo[1], lo[2]}, p[3];
  vol_mat_apply(m->ijk_to_lps, o, p);
  for (int r = 0; r < 3; r++) out->ijk_to_lps[r][3] = p[r];
}

/* label's bounding box centre */
static void centre(const struct mask *m, int label, int c[3])
{
  int lo[3] = {1 << 30, 1 << 30, 1 << 30}, hi[3] = {-1, -1, -1};
  for (int k = 0; k < m->dim[2]; k++)
    for (int j = 0; j < m->dim[1]; j++)
      for (int i = 0; i < m->dim[0]; i++)
        if (m->data[i + (size_t)m->dim[0] * (j + (size_t)m->dim[1] * k)] == label) {
          int p[3] = {i, j, k};
          for (int a = 0; a < 3; a++) {
            if (p[a] < lo[a]) lo[a] = p[a];
            if (p[a] > hi[a]) hi[a] = p[a];
          }
        }
  for (int a = 0; a < 3; a++) c[a] = (lo[a] + hi[a]) / 2;
}

/* blk[0] = 0: the whole mask; else a block of blk voxels around the label's centre */
static void real(const char *rel, int label, const char *name, double edge_vox, const int *blk)
{
  char path[512], err[300];
  struct mask m, b;
  snprintf(path, sizeof path, "%s", tp_test_data(rel));
  int rc = nii_read_mask(path, &m, err, sizeof err);
  if (rc) fprintf(stderr, "%s\n", err);
  assert_int_equal(rc, 0);
  double sp[3];
  vol_spacing(m.ijk_to_lps, sp);
  double vox = fmin(sp[0], fmin(sp[1], sp[2]));
  if (blk[0]) {
    int c[3], lo[3];
    centre(&m, label, c);
    for (int a = 0; a < 3; a++) lo[a] = c[a] - blk[a] / 2;
    crop(&m, lo, blk, &b);
    run(name, &b, label, edge_vox * vox, vox);
    mask_free(&b);
  } else run(name, &m, label, edge_vox * vox, vox);
  mask_free(&m);
}

static void test_ct_spleen_block(void **state)
{
  (void)state;
  int blk[3] = {40, 40, 20};
  real("ct-abdomen/reference/totalsegmentator.nii.gz", 1, "CT spleen (1) blk", 2.0, blk);
}

static void test_ct_liver_block(void **state)
{
  (void)state;
  int blk[3] = {40, 40, 20}; /* a block of the liver's middle, all 20 slices */
  real("ct-abdomen/reference/totalsegmentator.nii.gz", 5, "CT liver (5) blk", 2.0, blk);
}

static void test_mr_wm_block(void **state)
{
  (void)state;
  int blk[3] = {24, 24, 24};
  real("mr-brain/reference/fast_crisp_labels.nii.gz", 3, "MR WM (3) blk", 1.5, blk);
}

static void test_phantom_gm_block(void **state)
{
  (void)state;
  int blk[3] = {24, 28, 24};
  real("phantom/truth/labels.nii.gz", 2, "phantom GM blk", 1.5, blk);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_synthetic),        cmocka_unit_test(test_ct_spleen_block),
      cmocka_unit_test(test_ct_liver_block),   cmocka_unit_test(test_mr_wm_block),
      cmocka_unit_test(test_phantom_gm_block), cmocka_unit_test(test_fold_measure),
      cmocka_unit_test(test_thin_ridge),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
