/* Unit tests of worker/io/surfio.c: the format chosen by the name's ending (any case), unknown
 * endings refused with nothing written; the OFF read back exactly, its last line the frame; the
 * binary STL parsed here record by record (header text, count, float32 corners, unit normals
 * along the right-hand cross product, a degenerate triangle's zero normal); and VTK's own readers
 * (vtkSTLReader, vtkXMLPolyDataReader) loading the STL and the VTP with the same triangles as the
 * OFF and the frame Slicer reads from each (tests/data/mesh_frames.py --check, /usr/bin/python3).
 * The surface spans several compression blocks of the VTP, and one array fills a block exactly. */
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

#include "off.h"
#include "surfio.h"
#include "tp_err.h"
#include "tp_test.h"

/* A wavy height field of n x n quads (two triangles each) far from the origin, with
 * non-representable coordinates: (n+1)^2 vertices, 2 n^2 triangles. */
static void field(struct surface *s, int n)
{
  int p = n + 1;
  s->nv = p * p;
  s->nt = 2 * n * n;
  s->xyz = malloc(3 * (size_t)s->nv * sizeof(double));
  s->tri = malloc(3 * (size_t)s->nt * sizeof(int));
  assert_non_null(s->xyz);
  assert_non_null(s->tri);
  for (int j = 0; j < p; j++)
    for (int i = 0; i < p; i++) {
      double *x = s->xyz + 3 * (i + p * j);
      x[0] = -100.25 + 0.7 * i + 0.01 * sin(j);
      x[1] = 40.1 + 0.7 * j;
      x[2] = 1e3 / 3 + 3 * sin(0.3 * i) * cos(0.2 * j);
    }
  int t = 0;
  for (int j = 0; j < n; j++)
    for (int i = 0; i < n; i++) {
      int a = i + p * j, b = a + 1, c = a + p, d = c + 1;
      int q[6] = {a, b, d, a, d, c};
      memcpy(s->tri + 3 * t, q, sizeof q);
      t += 2;
    }
}

static void free_surface(struct surface *s)
{
  free(s->xyz);
  free(s->tri);
  memset(s, 0, sizeof *s);
}

static char *slurp(const char *path, size_t *n)
{
  FILE *f = fopen(path, "rb");
  assert_non_null(f);
  fseek(f, 0, SEEK_END);
  long len = ftell(f);
  rewind(f);
  char *p = malloc((size_t)len + 1);
  assert_non_null(p);
  assert_int_equal(fread(p, 1, (size_t)len, f), (size_t)len);
  p[len] = 0;
  fclose(f);
  *n = (size_t)len;
  return p;
}

static float get_f32(const uint8_t *p)
{
  uint32_t u = (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
  float f;
  memcpy(&f, &u, 4);
  return f;
}

static void test_format_by_name(void **state)
{
  (void)state;
  assert_int_equal(surfio_format("a/b.stl"), SURFIO_STL);
  assert_int_equal(surfio_format("B.STL"), SURFIO_STL);
  assert_int_equal(surfio_format("x.vtp"), SURFIO_VTP);
  assert_int_equal(surfio_format("x.off"), SURFIO_OFF);
  assert_int_equal(surfio_format("x.off.gz"), SURFIO_OFF);
  assert_int_equal(surfio_format("X.OFF.GZ"), SURFIO_OFF);
  const char *bad[] = {"x.vtu", "x.obj", "x.stl.gz", "x.gz", "stl", ".stl", "x.vtp.gz", "x", "", "d.stl/x", "d.stl/"};
  struct surface s;
  field(&s, 2);
  char err[256], path[128];
  for (size_t k = 0; k < sizeof bad / sizeof *bad; k++) {
    assert_int_equal(surfio_format(bad[k]), SURFIO_UNKNOWN);
    snprintf(path, sizeof path, "%s/%s", tp_test_dir(), bad[k]);
    err[0] = 0;
    assert_int_equal(surfio_write(bad[k][0] ? path : "", &s, err, sizeof err), TP_EINVAL);
    assert_non_null(strstr(err, SURFIO_ENDINGS));
    if (bad[k][0]) assert_int_equal(access(path, F_OK), -1);
  }
  /* a triangle index out of range: refused before anything is written */
  snprintf(path, sizeof path, "%s/badidx.stl", tp_test_dir());
  s.tri[5] = s.nv;
  assert_int_equal(surfio_write(path, &s, err, sizeof err), TP_EINVAL);
  assert_int_equal(access(path, F_OK), -1);
  s.tri[5] = 0;
  /* a directory that does not exist: TP_EIO, with the path in the message */
  assert_int_equal(surfio_write("/nonexistent/dir/s.vtp", &s, err, sizeof err), TP_EIO);
  assert_non_null(strstr(err, "/nonexistent/dir/s.vtp"));
  free_surface(&s);
}

static void test_off_roundtrip_and_frame(void **state)
{
  (void)state;
  struct surface s, r;
  char err[256], path[128];
  field(&s, 7);
  const char *names[] = {"s.off", "s.off.gz", "S.OFF.GZ"};
  for (size_t k = 0; k < 3; k++) {
    snprintf(path, sizeof path, "%s/%s", tp_test_dir(), names[k]);
    assert_int_equal(surfio_write(path, &s, err, sizeof err), 0);
    assert_int_equal(off_read(path, &r, err, sizeof err), 0);
    assert_int_equal(r.nv, s.nv);
    assert_int_equal(r.nt, s.nt);
    assert_memory_equal(r.xyz, s.xyz, 3 * (size_t)s.nv * sizeof(double));
    assert_memory_equal(r.tri, s.tri, 3 * (size_t)s.nt * sizeof(int));
    free(r.xyz);
    free(r.tri);
    size_t n;
    char *p = slurp(path, &n);
    if (k == 0) { /* plain: the last line names the frame */
      const char *want = OFF_FRAME_COMMENT "\n";
      assert_true(n > strlen(want));
      assert_string_equal(p + n - strlen(want), want);
      assert_non_null(strstr(want, "LPS"));
    } else { /* gzip, whatever the case of its ending */
      assert_true(n > 2 && (uint8_t)p[0] == 0x1f && (uint8_t)p[1] == 0x8b);
    }
    free(p);
  }
  free_surface(&s);
}

static void test_stl_records(void **state)
{
  (void)state;
  struct surface s;
  char err[256], path[128];
  field(&s, 5);
  /* one degenerate triangle (two corners equal): its normal is written as zero */
  s.tri[3 * 7 + 1] = s.tri[3 * 7];
  snprintf(path, sizeof path, "%s/s.stl", tp_test_dir());
  assert_int_equal(surfio_write(path, &s, err, sizeof err), 0);
  size_t n;
  uint8_t *p = (uint8_t *)slurp(path, &n);
  assert_int_equal(n, 84 + 50 * (size_t)s.nt);
  assert_memory_equal(p, SURFIO_STL_HEADER, strlen(SURFIO_STL_HEADER));
  for (size_t k = strlen(SURFIO_STL_HEADER); k < 80; k++) assert_int_equal(p[k], 0);
  assert_true(memcmp(p, "solid", 5) != 0);
  assert_non_null(strstr(SURFIO_STL_HEADER, "SPACE=LPS"));
  assert_int_equal(p[80] | p[81] << 8 | p[82] << 16 | (uint32_t)p[83] << 24, (uint32_t)s.nt);
  for (int t = 0; t < s.nt; t++) {
    const uint8_t *r = p + 84 + 50 * (size_t)t;
    const double *c[3];
    for (int k = 0; k < 3; k++) c[k] = s.xyz + 3 * s.tri[3 * t + k];
    for (int k = 0; k < 3; k++)
      for (int a = 0; a < 3; a++) assert_true(get_f32(r + 12 + 12 * k + 4 * a) == (float)c[k][a]);
    double u[3], v[3], x[3];
    for (int a = 0; a < 3; a++) {
      u[a] = c[1][a] - c[0][a];
      v[a] = c[2][a] - c[0][a];
    }
    x[0] = u[1] * v[2] - u[2] * v[1];
    x[1] = u[2] * v[0] - u[0] * v[2];
    x[2] = u[0] * v[1] - u[1] * v[0];
    double len = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    double nn = 0, dot = 0;
    for (int a = 0; a < 3; a++) {
      double na = get_f32(r + 4 * a);
      nn += na * na;
      dot += len > 0 ? na * x[a] / len : 0;
    }
    if (t == 7) {
      assert_true(len == 0 && nn == 0);
    } else {
      assert_true(fabs(nn - 1) < 1e-6);
      assert_true(dot > 1 - 1e-6);
    }
    assert_int_equal(r[48] | r[49], 0);
  }
  free(p);
  free_surface(&s);
}

static void test_vtk_readers(void **state)
{
  (void)state;
  struct surface s;
  char err[256], off[128], stl[128], vtp[128], cmd[512];
  /* 3721 vertices (89,304 bytes of points: two blocks), 7200 triangles (connectivity 172,800
   * bytes: three blocks, offsets 57,600: one partial block) */
  field(&s, 60);
  snprintf(off, sizeof off, "%s/f.off", tp_test_dir());
  snprintf(stl, sizeof stl, "%s/f.stl", tp_test_dir());
  snprintf(vtp, sizeof vtp, "%s/f.vtp", tp_test_dir());
  assert_int_equal(surfio_write(off, &s, err, sizeof err), 0);
  assert_int_equal(surfio_write(stl, &s, err, sizeof err), 0);
  assert_int_equal(surfio_write(vtp, &s, err, sizeof err), 0);
  snprintf(cmd, sizeof cmd, "/usr/bin/python3 tests/data/mesh_frames.py --check %s %s %s", off, stl, vtp);
  assert_int_equal(system(cmd), 0);
  free_surface(&s);
  /* 8192 triangles: the offsets array is exactly one block (65,536 bytes, last block size 0) */
  field(&s, 64);
  assert_int_equal(s.nt * 8, 65536);
  assert_int_equal(surfio_write(off, &s, err, sizeof err), 0);
  assert_int_equal(surfio_write(stl, &s, err, sizeof err), 0);
  assert_int_equal(surfio_write(vtp, &s, err, sizeof err), 0);
  assert_int_equal(system(cmd), 0);
  free_surface(&s);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_format_by_name),
      cmocka_unit_test(test_off_roundtrip_and_frame),
      cmocka_unit_test(test_stl_records),
      cmocka_unit_test(test_vtk_readers),
  };
  return cmocka_run_group_tests(tests, tp_test_dir_setup, tp_test_dir_teardown);
}
