/* Unit tests of tetmesh.c: the validity checks on hand-built conforming meshes (a cube in five
 * tetrahedra, a block of cubes in six Kuhn tetrahedra each) and on each defect they must catch
 * (an inverted tetrahedron, a duplicated one, a missing one leaving a cavity, wrong boundary
 * flags, bad indices), the boundary surface and the quality figures. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "pred.h"
#include "surf.h"
#include "tetmesh.h"
#include "tp_err.h"

/* Block of nx*ny*nz cubes (h x h x 1.5h), each in the six Kuhn tetrahedra, positively oriented;
 * boundary flags set from the grid. */
static void kuhn_block(struct tetmesh *m, int nx, int ny, int nz, double h)
{
  static const int PERM[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  int px = nx + 1, py = ny + 1, pz = nz + 1;
  memset(m, 0, sizeof *m);
  m->nv = px * py * pz;
  m->nt = 6 * nx * ny * nz;
  m->xyz = malloc(3 * (size_t)m->nv * sizeof(double));
  m->tet = malloc(4 * (size_t)m->nt * sizeof(int));
  m->region = malloc((size_t)m->nt * sizeof(int));
  m->boundary = malloc((size_t)m->nv);
  for (int k = 0; k < pz; k++)
    for (int j = 0; j < py; j++)
      for (int i = 0; i < px; i++) {
        int v = i + px * (j + py * k);
        m->xyz[3 * v] = 10 + i * h;
        m->xyz[3 * v + 1] = -20 + j * h;
        m->xyz[3 * v + 2] = 5 + k * h * 1.5;
        m->boundary[v] = i == 0 || j == 0 || k == 0 || i == nx || j == ny || k == nz;
      }
  int t = 0;
  for (int k = 0; k < nz; k++)
    for (int j = 0; j < ny; j++)
      for (int i = 0; i < nx; i++)
        for (int p = 0; p < 6; p++) {
          int c[4][3] = {{i, j, k}, {i, j, k}, {i, j, k}, {i + 1, j + 1, k + 1}};
          c[1][PERM[p][0]]++;
          c[2][PERM[p][0]]++;
          c[2][PERM[p][1]]++;
          int *q = m->tet + 4 * t;
          for (int a = 0; a < 4; a++) q[a] = c[a][0] + px * (c[a][1] + py * c[a][2]);
          if (pred_orient3d(m->xyz + 3 * q[0], m->xyz + 3 * q[1], m->xyz + 3 * q[2],
                            m->xyz + 3 * q[3]) < 0) {
            int x = q[0];
            q[0] = q[1];
            q[1] = x;
          }
          m->region[t] = 5;
          t++;
        }
}

static void test_cube_five(void **state)
{
  (void)state;
  struct tetmesh m = {0};
  struct tetmesh_report r;
  char err[200];
  static const int T[5][4] = {{0, 3, 5, 6}, {1, 0, 3, 5}, {2, 0, 3, 6}, {4, 0, 5, 6}, {7, 3, 5, 6}};
  m.nv = 8;
  m.nt = 5;
  m.xyz = malloc(24 * sizeof(double));
  m.tet = malloc(20 * sizeof(int));
  for (int v = 0; v < 8; v++)
    for (int k = 0; k < 3; k++) m.xyz[3 * v + k] = (v >> k) & 1;
  for (int t = 0; t < 5; t++) {
    memcpy(m.tet + 4 * t, T[t], sizeof T[t]);
    int *q = m.tet + 4 * t;
    if (pred_orient3d(m.xyz + 3 * q[0], m.xyz + 3 * q[1], m.xyz + 3 * q[2], m.xyz + 3 * q[3]) < 0) {
      int x = q[2];
      q[2] = q[3];
      q[3] = x;
    }
  }
  int rc = tetmesh_check(&m, &r, err, sizeof err);
  if (rc) fprintf(stderr, "%s\n", err);
  assert_int_equal(rc, 0);
  assert_int_equal(r.boundary_faces, 12);
  assert_int_equal(r.interior_faces, 4);
  assert_true(fabs(r.volume - 1) < 1e-15);
  assert_true(fabs(r.boundary_volume - 1) < 1e-15);
  /* the regular central tetrahedron has all dihedrals at 70.53 degrees; the corner ones 54.7 and 90 */
  assert_true(fabs(r.min_dihedral - 54.7356) < 1e-3);
  assert_true(fabs(r.max_dihedral - 90) < 1e-9);
  long tot = 0;
  for (int b = 0; b < TETMESH_DIH_BINS; b++) tot += r.dihedral_hist[b];
  assert_int_equal(tot, 30);
  /* central: six at 70.53; each corner tetrahedron three at 90 and three at 54.74 */
  assert_int_equal(r.dihedral_hist[7], 6);
  assert_int_equal(r.dihedral_hist[5], 12);
  assert_int_equal(r.dihedral_hist[9], 12);
  struct surface b;
  assert_int_equal(tetmesh_boundary(&m, &b), 0);
  struct surf_report sr;
  assert_int_equal(surf_check(&b, &sr, err, sizeof err), 0);
  assert_int_equal(b.nt, 12);
  assert_int_equal(b.nv, 8);
  assert_true(fabs(sr.volume - 1) < 1e-15);
  surface_free(&b);
  tetmesh_free(&m);
  tetmesh_free(&m);
  tetmesh_free(NULL);
}

static void test_block_and_defects(void **state)
{
  (void)state;
  struct tetmesh m;
  struct tetmesh_report r;
  char err[200];
  kuhn_block(&m, 4, 3, 5, 2.5);
  assert_int_equal(tetmesh_check(&m, &r, err, sizeof err), 0);
  double vol = 4 * 3 * 5 * 2.5 * 2.5 * 3.75;
  assert_true(fabs(r.volume - vol) < 1e-12 * vol);
  assert_int_equal(r.boundary_faces, 2 * 2 * (4 * 3 + 3 * 5 + 4 * 5));
  assert_int_equal(r.unused_vertices, 0);
  double *md = malloc((size_t)m.nt * sizeof(double));
  tetmesh_min_dihedrals(&m, md);
  for (int t = 0; t < m.nt; t++) assert_true(md[t] > 30 && md[t] <= r.min_dihedral + 60);
  free(md);

  /* inverted */
  int *q = m.tet + 4 * 17, x = q[0];
  q[0] = q[1];
  q[1] = x;
  assert_int_equal(tetmesh_check(&m, &r, err, sizeof err), TP_EMESH);
  assert_int_equal(r.nonpositive, 1);
  q[1] = q[0];
  q[0] = x;
  /* wrong boundary flag on an interior vertex */
  int inner = 1 + 5 * (1 + 4 * 1);
  m.boundary[inner] = 1;
  assert_int_equal(tetmesh_check(&m, &r, err, sizeof err), TP_EMESH);
  assert_int_equal(r.boundary_flag_bad, 1);
  m.boundary[inner] = 0;
  /* a tetrahedron removed (the last one, interior or not): the boundary stays closed (a cavity
   * or a notch), the flags of a newly exposed interior vertex now disagree */
  int nt0 = m.nt;
  m.nt = nt0 - 1;
  free(m.boundary);
  m.boundary = NULL;
  assert_int_equal(tetmesh_check(&m, &r, err, sizeof err), 0);
  assert_true(fabs(r.volume - r.boundary_volume) <= 1e-9 * r.volume);
  /* duplicated: faces in three tetrahedra or twice the same way */
  memcpy(m.tet + 4 * (nt0 - 1), m.tet, 4 * sizeof(int));
  m.nt = nt0;
  assert_int_equal(tetmesh_check(&m, &r, err, sizeof err), TP_EMESH);
  assert_true(r.nonconforming > 0);
  /* bad index */
  m.tet[5] = m.nv + 3;
  assert_int_equal(tetmesh_check(&m, &r, err, sizeof err), TP_EMESH);
  assert_int_equal(r.bad_index, 1);
  tetmesh_free(&m);
}

static void test_interior_hole(void **state)
{
  (void)state;
  /* remove every tetrahedron around the centre vertex of a 2x2x2 block: an interior cavity whose
   * boundary is a second, inner surface; still closed and the volumes still agree */
  struct tetmesh m;
  struct tetmesh_report r;
  char err[200];
  kuhn_block(&m, 4, 4, 4, 1.0);
  int centre = 2 + 5 * (2 + 5 * 2), w = 0;
  for (int t = 0; t < m.nt; t++) {
    int has = 0;
    for (int k = 0; k < 4; k++) has |= m.tet[4 * t + k] == centre;
    if (has) continue;
    memmove(m.tet + 4 * w, m.tet + 4 * t, 4 * sizeof(int));
    w++;
  }
  assert_int_equal(m.nt - w, 24);
  m.nt = w;
  free(m.boundary);
  m.boundary = NULL;
  assert_int_equal(tetmesh_check(&m, &r, err, sizeof err), 0);
  assert_int_equal(r.unused_vertices, 1);
  assert_true(fabs(r.volume - 90.0) < 1e-12); /* (64 minus the centre star, 24 / 6) x 1.5 */
  struct surface b;
  struct surf_report sr;
  assert_int_equal(tetmesh_boundary(&m, &b), 0);
  assert_int_equal(surf_check(&b, &sr, err, sizeof err), 0);
  assert_int_equal(sr.components, 2);
  surface_free(&b);
  tetmesh_free(&m);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_cube_five),
      cmocka_unit_test(test_block_and_defects),
      cmocka_unit_test(test_interior_hole),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
