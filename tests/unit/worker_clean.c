/* Unit tests of clean.c: the topology it computes from voxels against the marching-tetrahedra
 * surface's own (surf_check on mc_extract), on random masks; handles cut by the opening and
 * plugged by the closing while a ring of the anatomy's size keeps its hole; cavities filled; small
 * components removed; regions numbered by size and carried into the mesh's region labels. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "clean.h"
#include "mc.h"
#include "pipe.h"
#include "surf.h"
#include "tp_err.h"
#include "tp_test.h"

static void new_mask(struct mask *m, int nx, int ny, int nz, double sz)
{
  int dim[3] = {nx, ny, nz};
  assert_int_equal(mask_alloc(m, dim), 0);
  m->ijk_to_lps[2][2] = sz; /* anisotropic z, as CT */
}

static uint8_t *at(struct mask *m, int i, int j, int k)
{
  return &m->data[(size_t)i + (size_t)m->dim[0] * ((size_t)j + (size_t)m->dim[1] * k)];
}

static long count(const struct mask *m)
{
  long n = 0;
  for (size_t i = 0; i < vol_nvox3(m->dim); i++) n += m->data[i] != 0;
  return n;
}

/* voxels within r mm of centre c (mm, the grid's own frame), set to v */
static void ball(struct mask *m, const double c[3], double r, uint8_t v)
{
  double sp[3];
  vol_spacing(m->ijk_to_lps, sp);
  for (int k = 0; k < m->dim[2]; k++)
    for (int j = 0; j < m->dim[1]; j++)
      for (int i = 0; i < m->dim[0]; i++) {
        double d[3] = {i * sp[0] - c[0], j * sp[1] - c[1], k * sp[2] - c[2]};
        if (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= r * r) *at(m, i, j, k) = v;
      }
}

/* the surface's topology: surf_check on marching tetrahedra */
static void surface_topology(const struct mask *m, int *comp, int *genus)
{
  struct surface s = {0};
  struct surf_report r;
  char err[256];
  assert_int_equal(mc_extract(m, 0, &s, err, sizeof err), 0);
  int rc = surf_check(&s, &r, err, sizeof err);
  if (rc) fail_msg("surf_check: %s", err);
  *comp = r.components;
  *genus = r.genus;
  surface_free(&s);
}

/* random blobs (many handles, cavities and diagonal contacts): clean_topology's components +
 * cavities and genus equal the surface's components and genus */
static void test_topology_matches_surface(void **state)
{
  (void)state;
  uint64_t rs = 1717;
  for (int trial = 0; trial < 12; trial++) {
    struct mask m = {0};
    new_mask(&m, 14, 13, 11, 1);
    double p = 0.35 + 0.03 * (trial % 5);
    for (int k = 1; k < 10; k++)
      for (int j = 1; j < 12; j++)
        for (int i = 1; i < 13; i++) *at(&m, i, j, k) = tp_test_urand(&rs) < p;
    int c, cav, g, sc, sg;
    assert_int_equal(clean_topology(&m, 0, &c, &cav, &g), 0);
    surface_topology(&m, &sc, &sg);
    if (c + cav != sc || g != sg)
      fail_msg("trial %d: voxels say %d components + %d cavities, genus %d; the surface %d components, genus %d",
               trial, c, cav, g, sc, sg);
    mask_free(&m);
  }
}

/* a ball (radius 12 mm) with a thin bridge (1 voxel) arching over it: genus 1 from noise; the
 * opening cuts the bridge and leaves the ball whole */
static void test_opening_cuts_a_thin_handle(void **state)
{
  (void)state;
  struct mask m = {0}, out = {0};
  new_mask(&m, 40, 40, 40, 1);
  double c[3] = {20, 20, 20};
  ball(&m, c, 12, 1);
  long ballv = count(&m);
  /* an arch: up from the ball's top at x = 14, over at z = 35, down at x = 26 */
  for (int z = 28; z <= 35; z++) *at(&m, 14, 20, z) = *at(&m, 26, 20, z) = 1;
  for (int x = 14; x <= 26; x++) *at(&m, x, 20, 35) = 1;
  int cc, cav, g;
  assert_int_equal(clean_topology(&m, 0, &cc, &cav, &g), 0);
  assert_int_equal(g, 1);
  struct clean_opts o;
  clean_opts_profile(SEG_CT_ORGAN, &o);
  o.close_mm = 0;
  o.open_mm = 1.5;
  struct clean_report r;
  char err[256];
  assert_int_equal(clean_mask(&m, 0, &o, &out, &r, err, sizeof err), 0);
  assert_int_equal(r.genus_before, 1);
  assert_int_equal(r.genus_after, 0);
  assert_int_equal(r.components_after, 1);
  assert_true(r.opened_pieces >= 1);
  /* the ball itself kept: no more than its outermost shell's bumps lost */
  long kept = 0;
  for (size_t i = 0; i < vol_nvox3(m.dim); i++) kept += out.data[i] && m.data[i];
  assert_true(kept >= ballv - ballv / 50);
  int sc, sg;
  surface_topology(&out, &sc, &sg);
  assert_int_equal(sg, 0);
  mask_free(&out);
  mask_free(&m);
}

/* a ball with a narrow tunnel (2 x 2 voxels) drilled through: the closing plugs it */
static void test_closing_plugs_a_narrow_tunnel(void **state)
{
  (void)state;
  struct mask m = {0}, out = {0};
  new_mask(&m, 36, 36, 36, 1);
  double c[3] = {18, 18, 18};
  ball(&m, c, 12, 1);
  for (int z = 0; z < 36; z++)
    for (int y = 17; y <= 18; y++)
      for (int x = 17; x <= 18; x++) *at(&m, x, y, z) = 0;
  struct clean_opts o;
  clean_opts_profile(SEG_CT_ORGAN, &o);
  o.open_mm = 0;
  o.close_mm = 2;
  struct clean_report r;
  char err[256];
  assert_int_equal(clean_mask(&m, 0, &o, &out, &r, err, sizeof err), 0);
  assert_int_equal(r.genus_before, 1);
  assert_int_equal(r.genus_after, 0);
  assert_true(r.closed_pieces >= 1);
  mask_free(&out);
  mask_free(&m);
}

/* a ring of the anatomy's size (tube radius 5 mm around a 10 mm hole) keeps its hole under the
 * ct-organ profile: neither pass may take it away */
static void test_large_ring_keeps_its_hole(void **state)
{
  (void)state;
  struct mask m = {0}, out = {0};
  new_mask(&m, 48, 48, 24, 2);
  for (int k = 0; k < 24; k++)
    for (int j = 0; j < 48; j++)
      for (int i = 0; i < 48; i++) {
        double x = i - 24.0, y = j - 24.0, z = 2.0 * k - 24.0;
        double rr = sqrt(x * x + y * y) - 15.0;
        if (rr * rr + z * z <= 25.0) *at(&m, i, j, k) = 1;
      }
  struct clean_opts o;
  clean_opts_profile(SEG_CT_ORGAN, &o);
  struct clean_report r;
  char err[256];
  assert_int_equal(clean_mask(&m, 0, &o, &out, &r, err, sizeof err), 0);
  assert_int_equal(r.genus_before, 1);
  assert_int_equal(r.genus_after, 1);
  assert_true(r.voxels_after >= r.voxels_before - r.voxels_before / 20);
  mask_free(&out);
  mask_free(&m);
}

/* a hollow ball, a second smaller ball and a speck: cavity filled, speck removed, the two balls
 * regions 1 (the larger) and 2; then meshed, each part of the mesh carries its region */
static void test_cavity_small_and_regions(void **state)
{
  (void)state;
  struct mask m = {0}, out = {0};
  new_mask(&m, 50, 30, 30, 1);
  double c1[3] = {15, 15, 15}, c2[3] = {38, 15, 15};
  ball(&m, c1, 10, 1);
  ball(&m, c1, 4, 0); /* the cavity */
  ball(&m, c2, 6, 1);
  *at(&m, 47, 27, 27) = 1; /* a speck of 1 mm^3 */
  struct clean_opts o;
  clean_opts_profile(SEG_GENERIC, &o);
  struct clean_report r;
  char err[256];
  assert_int_equal(clean_mask(&m, 0, &o, &out, &r, err, sizeof err), 0);
  assert_int_equal(r.components_before, 3);
  assert_int_equal(r.cavities_before, 1);
  assert_int_equal(r.components_after, 2);
  assert_int_equal(r.cavities_after, 0);
  assert_int_equal(r.small_removed, 1);
  assert_int_equal(r.regions, 2);
  assert_int_equal(*at(&out, 15, 15, 15), 1); /* the cavity's centre, filled, region 1 */
  assert_int_equal(*at(&out, 38, 15, 15), 2);
  assert_int_equal(*at(&out, 47, 27, 27), 0);
  mask_free(&out);

  /* the mesh: quality off for speed; two parts, regions 1 and 2, volumes in that order */
  struct pipe_mesh_opts po;
  pipe_mesh_opts_default(&po);
  po.edge_mm = 0;
  po.cdt.quality = 0;
  struct pipe_mesh_report pr;
  struct tetmesh tm = {0};
  int rc = pipe_mesh(&m, &po, &tm, &pr, err, sizeof err);
  if (rc) fail_msg("pipe_mesh: %s", err);
  assert_int_equal(pr.regions, 2);
  double vol[3] = {0, 0, 0};
  for (int t = 0; t < tm.nt; t++) {
    assert_true(tm.region[t] == 1 || tm.region[t] == 2);
    const double *a = tm.xyz + 3 * tm.tet[4 * t], *b = tm.xyz + 3 * tm.tet[4 * t + 1];
    const double *cc = tm.xyz + 3 * tm.tet[4 * t + 2], *d = tm.xyz + 3 * tm.tet[4 * t + 3];
    double u[3], v[3], w[3];
    for (int k = 0; k < 3; k++) u[k] = b[k] - a[k], v[k] = cc[k] - a[k], w[k] = d[k] - a[k];
    vol[tm.region[t]] += (u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) +
                          u[2] * (v[0] * w[1] - v[1] * w[0])) / 6;
  }
  /* the filled ball of radius 10 and the ball of radius 6 */
  assert_true(fabs(vol[1] - 4.0 / 3 * M_PI * 1000) < 0.1 * 4.0 / 3 * M_PI * 1000);
  assert_true(fabs(vol[2] - 4.0 / 3 * M_PI * 216) < 0.15 * 4.0 / 3 * M_PI * 216);
  assert_int_equal(pr.clean.genus_after, pr.surface.genus);
  assert_int_equal(pr.clean.components_after + pr.clean.cavities_after, pr.surface.components);
  tetmesh_free(&tm);
  mask_free(&m);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(test_topology_matches_surface),
    cmocka_unit_test(test_opening_cuts_a_thin_handle),
    cmocka_unit_test(test_closing_plugs_a_narrow_tunnel),
    cmocka_unit_test(test_large_ring_keeps_its_hole),
    cmocka_unit_test(test_cavity_small_and_regions),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
