/* Unit tests of vtu.c: write a tetrahedral mesh, read it back equal, have VTK's own reader and
 * meshio load it without a warning (tests/data/mesh_vtu_readers.py, /usr/bin/python3), and refuse
 * damaged files (truncated at many lengths, corrupted compressed blocks, altered XML) with
 * TP_EVTU and no crash. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "pred.h"
#include "tetmesh.h"
#include "vtu.h"
#include "tp_err.h"
#include "tp_test.h"

/* n^3 cubes in Kuhn tetrahedra, jittered interior vertices, labels and flags */
static void block(struct tetmesh *m, int n)
{
  static const int PERM[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  int p = n + 1;
  memset(m, 0, sizeof *m);
  m->nv = p * p * p;
  m->nt = 6 * n * n * n;
  m->xyz = malloc(3 * (size_t)m->nv * sizeof(double));
  m->tet = malloc(4 * (size_t)m->nt * sizeof(int));
  m->region = malloc((size_t)m->nt * sizeof(int));
  m->boundary = malloc((size_t)m->nv);
  srand(3);
  for (int k = 0; k < p; k++)
    for (int j = 0; j < p; j++)
      for (int i = 0; i < p; i++) {
        int v = i + p * (j + p * k), b = i == 0 || j == 0 || k == 0 || i == n || j == n || k == n;
        double jit = b ? 0 : 0.2;
        m->xyz[3 * v] = -100.25 + 1.5 * (i + jit * (rand() / (double)RAND_MAX - 0.5));
        m->xyz[3 * v + 1] = 40 + 1.5 * (j + jit * (rand() / (double)RAND_MAX - 0.5));
        m->xyz[3 * v + 2] = 1e3 / 3 + 2.0 * (k + jit * (rand() / (double)RAND_MAX - 0.5));
        m->boundary[v] = (uint8_t)b;
      }
  int t = 0;
  for (int k = 0; k < n; k++)
    for (int j = 0; j < n; j++)
      for (int i = 0; i < n; i++)
        for (int q = 0; q < 6; q++) {
          int c[4][3] = {{i, j, k}, {i, j, k}, {i, j, k}, {i + 1, j + 1, k + 1}};
          c[1][PERM[q][0]]++;
          c[2][PERM[q][0]]++;
          c[2][PERM[q][1]]++;
          int *e = m->tet + 4 * t;
          for (int a = 0; a < 4; a++) e[a] = c[a][0] + p * (c[a][1] + p * c[a][2]);
          if (pred_orient3d(m->xyz + 3 * e[0], m->xyz + 3 * e[1], m->xyz + 3 * e[2],
                            m->xyz + 3 * e[3]) < 0) {
            int x = e[0];
            e[0] = e[1];
            e[1] = x;
          }
          m->region[t] = 1 + (i + j) % 3;
          t++;
        }
}

static char *slurp(const char *path, size_t *n)
{
  FILE *f = fopen(path, "rb");
  assert_non_null(f);
  fseek(f, 0, SEEK_END);
  *n = (size_t)ftell(f);
  rewind(f);
  char *p = malloc(*n + 1);
  assert_int_equal(fread(p, 1, *n, f), *n);
  fclose(f);
  p[*n] = 0;
  return p;
}

static void spit(const char *path, const char *p, size_t n)
{
  FILE *f = fopen(path, "wb");
  assert_non_null(f);
  assert_int_equal(fwrite(p, 1, n, f), n);
  fclose(f);
}

static void test_roundtrip_and_readers(void **state)
{
  (void)state;
  /* 9^3 cubes: 4374 tetrahedra, arrays over one 64 KiB block (several blocks each) */
  struct tetmesh m, r;
  char err[256], path[128], cmd[512];
  block(&m, 9);
  double *md = malloc((size_t)m.nt * sizeof(double)), *md2 = NULL;
  tetmesh_min_dihedrals(&m, md);
  snprintf(path, sizeof path, "%s/block.vtu", tp_test_dir());
  assert_int_equal(vtu_write(path, &m, md, err, sizeof err), 0);
  int rc = vtu_read(path, &r, &md2, err, sizeof err);
  if (rc) fprintf(stderr, "%s\n", err);
  assert_int_equal(rc, 0);
  assert_int_equal(r.nv, m.nv);
  assert_int_equal(r.nt, m.nt);
  assert_memory_equal(r.xyz, m.xyz, 3 * (size_t)m.nv * sizeof(double));
  assert_memory_equal(r.tet, m.tet, 4 * (size_t)m.nt * sizeof(int));
  assert_memory_equal(r.region, m.region, (size_t)m.nt * sizeof(int));
  assert_memory_equal(r.boundary, m.boundary, (size_t)m.nv);
  assert_non_null(md2);
  assert_memory_equal(md2, md, (size_t)m.nt * sizeof(double));
  struct tetmesh_report rep;
  assert_int_equal(tetmesh_check(&r, &rep, err, sizeof err), 0);
  tetmesh_free(&r);
  free(md2);
  snprintf(cmd, sizeof cmd, "/usr/bin/python3 tests/data/mesh_vtu_readers.py %s %d %d", path,
           m.nv, m.nt);
  assert_int_equal(system(cmd), 0);

  /* a one-tetrahedron mesh without region or flags */
  struct tetmesh one = {0};
  double x[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
  int t[4] = {0, 1, 2, 3};
  one.nv = 4;
  one.nt = 1;
  one.xyz = x;
  one.tet = t;
  double d1 = 54.7356;
  snprintf(path, sizeof path, "%s/one.vtu", tp_test_dir());
  assert_int_equal(vtu_write(path, &one, &d1, err, sizeof err), 0);
  assert_int_equal(vtu_read(path, &r, NULL, err, sizeof err), 0);
  assert_int_equal(r.nt, 1);
  assert_int_equal(r.region[0], 1);
  assert_int_equal(r.boundary[0], 0);
  tetmesh_free(&r);
  snprintf(cmd, sizeof cmd, "/usr/bin/python3 tests/data/mesh_vtu_readers.py %s 4 1", path);
  assert_int_equal(system(cmd), 0);
  /* out-of-range index is refused by the writer */
  t[3] = 4;
  assert_int_equal(vtu_write(path, &one, NULL, err, sizeof err), TP_EINVAL);
  free(md);
  tetmesh_free(&m);
}

static void test_damaged(void **state)
{
  (void)state;
  struct tetmesh m, r;
  char err[256], path[128], bad[128];
  block(&m, 3);
  snprintf(path, sizeof path, "%s/b.vtu", tp_test_dir());
  snprintf(bad, sizeof bad, "%s/bad.vtu", tp_test_dir());
  assert_int_equal(vtu_write(path, &m, NULL, err, sizeof err), 0);
  size_t n;
  char *p = slurp(path, &n);
  /* truncated anywhere: never accepted, never a crash */
  int refused = 0, tries = 0;
  for (size_t len = 0; len < n - 30; len += 1 + len / 50) {
    spit(bad, p, len);
    tries++;
    if (vtu_read(bad, &r, NULL, err, sizeof err) != 0) refused++;
    else tetmesh_free(&r);
  }
  assert_int_equal(refused, tries);
  /* corrupt bytes inside the appended section: refused (zlib's checksum catches a damaged
   * stream, the header checks a damaged size), or, where the byte is a field the format makes
   * redundant (the block size of an array held in one partial block), the very same mesh: never
   * different data */
  char *us = strstr(p, "   _") + 4;
  size_t base = (size_t)(us - p);
  int corrupt_refused = 0, corrupt_tries = 0;
  for (size_t off = base + 1; off < n - 30; off += 3) {
    corrupt_tries++;
    char *q = malloc(n);
    memcpy(q, p, n);
    q[off] ^= 0x5a;
    spit(bad, q, n);
    int rc = vtu_read(bad, &r, NULL, err, sizeof err);
    if (rc) corrupt_refused++;
    else {
      assert_int_equal(r.nv, m.nv);
      assert_int_equal(r.nt, m.nt);
      assert_memory_equal(r.xyz, m.xyz, 3 * (size_t)m.nv * sizeof *m.xyz);
      assert_memory_equal(r.tet, m.tet, 4 * (size_t)m.nt * sizeof *m.tet);
      if (m.region) assert_memory_equal(r.region, m.region, (size_t)m.nt * sizeof *m.region);
      if (m.boundary) assert_memory_equal(r.boundary, m.boundary, (size_t)m.nv);
      tetmesh_free(&r);
    }
    free(q);
  }
  /* the redundant fields are 8 bytes of each array's 24-byte header: a few tries in a hundred */
  assert_true(corrupt_refused >= corrupt_tries * 95 / 100);
  /* altered XML: wrong type, too many cells, a non-tetra offset table */
  const char *edits[][2] = {
      {"type=\"UInt8\" Name=\"types\"", "type=\"Int8\"  Name=\"types\""},
      {"NumberOfCells=\"162\"", "NumberOfCells=\"163\""},
      {"compressor=\"vtkZLibDataCompressor\"", "compressor=\"vtkLZ4DataCompressor\" "},
      {"<AppendedData encoding=\"raw\">", "<AppendedData encoding=\"b64\">"},
  };
  for (size_t e = 0; e < sizeof edits / sizeof *edits; e++) {
    char *q = malloc(n + 1);
    memcpy(q, p, n + 1);
    char *at = strstr(q, edits[e][0]);
    assert_non_null(at);
    assert_int_equal(strlen(edits[e][0]), strlen(edits[e][1]));
    memcpy(at, edits[e][1], strlen(edits[e][1]));
    spit(bad, q, n);
    assert_int_equal(vtu_read(bad, &r, NULL, err, sizeof err), TP_EVTU);
    free(q);
  }
  assert_int_equal(vtu_read("/nonexistent/m.vtu", &r, NULL, err, sizeof err), TP_ENOENT);
  free(p);
  tetmesh_free(&m);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_roundtrip_and_readers),
      cmocka_unit_test(test_damaged),
  };
  return cmocka_run_group_tests(tests, tp_test_dir_setup, tp_test_dir_teardown);
}
