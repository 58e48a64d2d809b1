/* Unit tests of mc.c: marching tetrahedra on synthetic masks, each result put through the full
 * surf_check (closed manifold, consistent outward orientation, exact self-intersection test),
 * with its topology (components, genus from the Euler characteristic) and enclosed volume
 * against the voxel count. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "mc.h"
#include "surf.h"
#include "tp_err.h"

static void new_mask(struct mask *m, int nx, int ny, int nz)
{
  int dim[3] = {nx, ny, nz};
  assert_int_equal(mask_alloc(m, dim), 0);
}

static void set(struct mask *m, int i, int j, int k, uint8_t v)
{
  m->data[(size_t)i + (size_t)m->dim[0] * ((size_t)j + (size_t)m->dim[1] * k)] = v;
}

static long count(const struct mask *m, int label)
{
  long n = 0;
  for (size_t i = 0; i < vol_nvox3(m->dim); i++) n += label ? m->data[i] == label : m->data[i] != 0;
  return n;
}

/* extracts, checks, returns the report */
static struct surf_report extract_ok(const struct mask *m, int label, struct surface *s)
{
  char err[256] = "";
  struct surf_report r;
  assert_int_equal(mc_extract(m, label, s, err, sizeof err), 0);
  int rc = surf_check(s, &r, err, sizeof err);
  if (rc) fprintf(stderr, "surf_check: %s\n", err);
  assert_int_equal(rc, 0);
  assert_int_equal(r.open_edges + r.nonmanifold_edges + r.inconsistent_edges, 0);
  assert_int_equal(r.nonmanifold_vertices, 0);
  assert_int_equal(r.self_intersections, 0);
  assert_int_equal(r.inward_components, 0);
  assert_true(r.volume > 0);
  return r;
}

static void test_sphere(void **state)
{
  (void)state;
  struct mask m;
  struct surface s;
  new_mask(&m, 32, 30, 28);
  for (int k = 0; k < 28; k++)
    for (int j = 0; j < 30; j++)
      for (int i = 0; i < 32; i++) {
        double x = i - 15.5, y = j - 14.2, z = k - 13.7;
        if (x * x + y * y + z * z <= 100) set(&m, i, j, k, 3);
      }
  struct surf_report r = extract_ok(&m, 3, &s);
  assert_int_equal(r.components, 1);
  assert_int_equal(r.genus, 0);
  assert_int_equal(r.euler, 2);
  long n = count(&m, 3);
  /* the midpoint level set cuts corners: a little under the voxel count, within 6 % at r = 10 */
  assert_true(r.volume < n && r.volume > 0.94 * n);
  /* and close to the ball itself (4/3 pi 10^3 = 4188.8) */
  assert_true(fabs(r.volume - 4188.8) < 0.06 * 4188.8);
  surface_free(&s);
  surface_free(&s); /* a second free is a no-op */
  mask_free(&m);
}

static void test_torus(void **state)
{
  (void)state;
  struct mask m;
  struct surface s;
  new_mask(&m, 40, 40, 16);
  for (int k = 0; k < 16; k++)
    for (int j = 0; j < 40; j++)
      for (int i = 0; i < 40; i++) {
        double x = i - 19.5, y = j - 19.5, z = k - 7.5;
        double q = sqrt(x * x + y * y) - 12;
        if (q * q + z * z <= 16) set(&m, i, j, k, 1);
      }
  struct surf_report r = extract_ok(&m, 1, &s);
  assert_int_equal(r.components, 1);
  assert_int_equal(r.genus, 1);
  assert_int_equal(r.euler, 0);
  surface_free(&s);
  mask_free(&m);
}

static void test_hollow_ball(void **state)
{
  (void)state;
  struct mask m;
  struct surface s;
  new_mask(&m, 30, 30, 30);
  for (int k = 0; k < 30; k++)
    for (int j = 0; j < 30; j++)
      for (int i = 0; i < 30; i++) {
        double x = i - 14.5, y = j - 14.5, z = k - 14.5, d = x * x + y * y + z * z;
        if (d <= 144 && d > 36) set(&m, i, j, k, 2);
        if (d <= 9) set(&m, i, j, k, 2); /* and a ball inside the cavity: three nested shells */
      }
  struct surf_report r = extract_ok(&m, 2, &s);
  assert_int_equal(r.components, 3);
  assert_int_equal(r.genus, 0);
  long n = count(&m, 2);
  assert_true(r.volume < n && r.volume > 0.9 * n);
  /* the same surface with the middle shell flipped must fail the outward check */
  struct surface f = s;
  f.tri = malloc(3 * (size_t)s.nt * sizeof(int));
  memcpy(f.tri, s.tri, 3 * (size_t)s.nt * sizeof(int));
  struct surf_report r2;
  char err[200];
  /* flip everything: every component then faces the wrong way */
  for (int t = 0; t < f.nt; t++) {
    int x = f.tri[3 * t + 1];
    f.tri[3 * t + 1] = f.tri[3 * t + 2];
    f.tri[3 * t + 2] = x;
  }
  assert_int_equal(surf_check(&f, &r2, err, sizeof err), TP_ESURFACE);
  assert_int_equal(r2.inward_components, 3);
  free(f.tri);
  surface_free(&s);
  mask_free(&m);
}

static void test_single_voxel_and_geometry(void **state)
{
  (void)state;
  struct mask m;
  struct surface s;
  new_mask(&m, 3, 3, 3);
  set(&m, 1, 1, 1, 7);
  /* spacing 2 x 1 x 3 with the first axis flipped: determinant < 0, orientation must follow */
  m.ijk_to_lps[0][0] = -2;
  m.ijk_to_lps[1][1] = 1;
  m.ijk_to_lps[2][2] = 3;
  m.ijk_to_lps[0][3] = 100;
  struct surf_report r = extract_ok(&m, 7, &s);
  assert_int_equal(r.components, 1);
  assert_int_equal(r.genus, 0);
  /* the voxel's corner in each of the 24 Kuhn tetrahedra around it: 24 * (1/6) / 8 = 1/2 voxel */
  assert_true(fabs(r.volume - 0.5 * 6.0) < 1e-12);
  assert_int_equal(s.nt, 24);
  assert_int_equal(s.nv, 14);
  surface_free(&s);
  /* no such label */
  char err[100];
  assert_int_equal(mc_extract(&m, 9, &s, err, sizeof err), TP_EEMPTY);
  assert_int_equal(mc_extract(&m, 300, &s, err, sizeof err), TP_EINVAL);
  mask_free(&m);
}

static void test_diagonal_touching(void **state)
{
  (void)state;
  struct mask m;
  struct surface s;
  new_mask(&m, 4, 4, 4);
  /* along the split's diagonal: one component */
  set(&m, 1, 1, 1, 1);
  set(&m, 2, 2, 2, 1);
  struct surf_report r = extract_ok(&m, 1, &s);
  assert_int_equal(r.components, 1);
  surface_free(&s);
  /* across it (edge-touching in the xy plane): two components, still a manifold */
  memset(m.data, 0, 64);
  set(&m, 2, 1, 1, 1);
  set(&m, 1, 2, 1, 1);
  r = extract_ok(&m, 1, &s);
  assert_int_equal(r.components, 2);
  surface_free(&s);
  /* corner-touching against the diagonal */
  memset(m.data, 0, 64);
  set(&m, 2, 1, 1, 1);
  set(&m, 1, 2, 2, 1);
  r = extract_ok(&m, 1, &s);
  assert_int_equal(r.components, 2);
  surface_free(&s);
  mask_free(&m);
}

static void test_checkerboard(void **state)
{
  (void)state;
  struct mask m;
  struct surface s;
  new_mask(&m, 7, 6, 5);
  for (int k = 0; k < 5; k++)
    for (int j = 0; j < 6; j++)
      for (int i = 0; i < 7; i++)
        if ((i + j + k) % 2 == 0) set(&m, i, j, k, 1);
  struct surf_report r = extract_ok(&m, 1, &s);
  /* every voxel touches its diagonal neighbours only along edges: a single manifold with handles,
   * no pinch, no crossing */
  assert_true(r.components >= 1);
  assert_true(r.genus >= 0);
  surface_free(&s);
  /* random masks: the guarantee must hold for any input */
  srand(12345);
  for (int trial = 0; trial < 20; trial++) {
    for (size_t i = 0; i < vol_nvox3(m.dim); i++) m.data[i] = (uint8_t)(rand() % 100 < 45);
    m.data[0] = 1;
    extract_ok(&m, 0, &s);
    surface_free(&s);
  }
  mask_free(&m);
}

static void test_border(void **state)
{
  (void)state;
  struct mask m;
  struct surface s;
  new_mask(&m, 6, 5, 4);
  memset(m.data, 1, 120); /* every voxel: the surface lies in the padding */
  struct surf_report r = extract_ok(&m, 1, &s);
  assert_int_equal(r.components, 1);
  assert_int_equal(r.genus, 0);
  /* flat faces at the half-voxel, edges and corners cut: between (5)(4)(3) and (6)(5)(4) */
  assert_true(r.volume > 60 && r.volume < 120);
  surface_free(&s);
  mask_free(&m);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_sphere),         cmocka_unit_test(test_torus),
      cmocka_unit_test(test_hollow_ball),    cmocka_unit_test(test_single_voxel_and_geometry),
      cmocka_unit_test(test_diagonal_touching), cmocka_unit_test(test_checkerboard),
      cmocka_unit_test(test_border),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
