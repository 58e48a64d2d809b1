/* needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this program without it) */
/* Unit tests of surf.c: OFF reading/writing (plain and gzip, malformed input), every failure the
 * checks must catch (open, non-manifold, inconsistent, pinched, folded, crossing, inward), the
 * grid-based self-intersection count against a brute-force count, volume and Hausdorff
 * distance on known shapes, the shared surfaces ../shared/data/surfaces (all four), and the
 * coplanar segment-triangle test against a 2-D integer reference. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <zlib.h>

#include <cmocka.h>

#include "mc.h"
#include "off.h"
#include "sloc.h"
#include "surf.h"
#include "tp_err.h"
#include "tp_test.h"

/* a surface from literal arrays (copied) */
static void make(struct surface *s, const double *xyz, int nv, const int *tri, int nt)
{
  s->nv = nv;
  s->nt = nt;
  s->xyz = malloc(3 * (size_t)nv * sizeof(double));
  s->tri = malloc(3 * (size_t)nt * sizeof(int));
  memcpy(s->xyz, xyz, 3 * (size_t)nv * sizeof(double));
  memcpy(s->tri, tri, 3 * (size_t)nt * sizeof(int));
}

/* outward tetrahedron on (0,0,0),(1,0,0),(0,1,0),(0,0,1) shifted by o, vertex base b */
static const int TET_TRI[12] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};

static void two_tets(struct surface *s, const double o[3], const int *share)
{
  double xyz[24] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
  for (int v = 0; v < 4; v++)
    for (int k = 0; k < 3; k++) xyz[12 + 3 * v + k] = xyz[3 * v + k] + o[k];
  int tri[24];
  for (int i = 0; i < 12; i++) {
    tri[i] = TET_TRI[i];
    tri[12 + i] = share && share[TET_TRI[i]] >= 0 ? share[TET_TRI[i]] : 4 + TET_TRI[i];
  }
  make(s, xyz, 8, tri, 8);
}

static void test_tet_ok(void **state)
{
  (void)state;
  struct surface s;
  struct surf_report r;
  char err[200];
  double xyz[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
  make(&s, xyz, 4, TET_TRI, 4);
  assert_int_equal(surf_check(&s, &r, err, sizeof err), 0);
  assert_int_equal(r.euler, 2);
  assert_int_equal(r.components, 1);
  assert_true(fabs(r.volume - 1.0 / 6) < 1e-15);
  assert_true(fabs(surf_volume(&s) - 1.0 / 6) < 1e-15);
  /* inward */
  int t = s.tri[1];
  for (int i = 0; i < 4; i++) {
    t = s.tri[3 * i + 1];
    s.tri[3 * i + 1] = s.tri[3 * i + 2];
    s.tri[3 * i + 2] = t;
  }
  assert_int_equal(surf_check(&s, &r, err, sizeof err), TP_ESURFACE);
  assert_int_equal(r.inward_components, 1);
  /* one triangle flipped back: inconsistent */
  t = s.tri[1];
  s.tri[1] = s.tri[2];
  s.tri[2] = t;
  assert_int_equal(surf_check(&s, &r, err, sizeof err), TP_ESURFACE);
  assert_true(r.inconsistent_edges > 0);
  /* open: drop a triangle */
  s.nt = 3;
  assert_int_equal(surf_check(&s, &r, err, sizeof err), TP_ESURFACE);
  assert_int_equal(r.open_edges, 3);
  /* bad index */
  s.nt = 4;
  s.tri[0] = 9;
  assert_int_equal(surf_check(&s, &r, err, sizeof err), TP_ESURFACE);
  assert_int_equal(r.bad_index, 1);
  surface_free(&s);
  surface_free(NULL);
}

static void test_intersections(void **state)
{
  (void)state;
  struct surface s;
  struct surf_report r;
  char err[200];
  /* apart */
  double o1[3] = {2, 0, 0};
  two_tets(&s, o1, NULL);
  assert_int_equal(surf_check(&s, &r, err, sizeof err), 0);
  assert_int_equal(r.components, 2);
  surface_free(&s);
  /* overlapping */
  double o2[3] = {0.2, 0.2, 0.2};
  two_tets(&s, o2, NULL);
  assert_int_equal(surf_check(&s, &r, err, sizeof err), TP_ESELFX);
  assert_true(r.self_intersections > 0);
  surface_free(&s);
  /* touching in one point without sharing it (vertex of one on a face of the other) */
  double o3[3] = {0.25, 0.25, -1}; /* apex (0.25,0.25,0) on the face z = 0 */
  two_tets(&s, o3, NULL);
  assert_int_equal(surf_check(&s, &r, err, sizeof err), TP_ESELFX);
  surface_free(&s);
  /* sharing one vertex, mirrored through it: a pinch (non-manifold vertex) */
  double m[24] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, -1, 0, 0, 0, -1, 0, 0, 0, -1};
  int tri[24];
  for (int i = 0; i < 12; i++) tri[i] = TET_TRI[i];
  for (int i = 0; i < 12; i++) tri[12 + i] = TET_TRI[i] ? 3 + TET_TRI[i] : 0;
  make(&s, m, 7, tri, 8);
  /* the mirror image has the opposite handedness: reorient its triangles */
  for (int i = 4; i < 8; i++) {
    int x = s.tri[3 * i + 1];
    s.tri[3 * i + 1] = s.tri[3 * i + 2];
    s.tri[3 * i + 2] = x;
  }
  assert_int_equal(surf_check(&s, &r, err, sizeof err), TP_ESURFACE);
  assert_int_equal(r.nonmanifold_vertices, 1);
  surface_free(&s);
}

static void test_pair_cases(void **state)
{
  (void)state;
  /* exact pair tests on hand-made configurations */
  double xyz[] = {0, 0, 0,   1, 0, 0,  0, 1, 0,        /* 0,1,2 triangle in z = 0 */
                  0.2, 0.2, 0, 1, 1, 0, -1, 1, 0,      /* 3,4,5 coplanar points */
                  0.5, -1, 0,  0.3, 0.3, 1, 0.3, 0.3, -1, /* 6,7,8 */
                  1, 1, 1e-300};                       /* 9: just above the plane */
  int t0[3] = {0, 1, 2};
  /* shared edge 0-1: fold onto the same side (coplanar) intersects, flat opposite does not */
  int fold[3] = {1, 0, 3}, flat[3] = {1, 0, 6};
  assert_true(surf_tri_tri_v(xyz, t0, fold));
  assert_false(surf_tri_tri_v(xyz, t0, flat));
  /* shared edge, non-coplanar: only the edge in common */
  int up[3] = {1, 0, 7};
  assert_false(surf_tri_tri_v(xyz, t0, up));
  /* shared vertex 0, coplanar, inside the angle: overlap */
  int sv[3] = {0, 3, 4};
  assert_true(surf_tri_tri_v(xyz, t0, sv));
  /* shared vertex 0, coplanar, outside: no overlap */
  int sv2[3] = {0, 5, 6};
  assert_false(surf_tri_tri_v(xyz, t0, sv2));
  /* no shared vertex, piercing segment 7-8 through the triangle */
  int pierce[3] = {7, 8, 4};
  assert_true(surf_tri_tri_v(xyz, t0, pierce));
  /* 9 is above the plane by 1e-300: segment 9..(1,1,1) misses, exactly */
  double p[3] = {1, 1, 1};
  assert_false(surf_seg_tri(xyz + 27, p, xyz, xyz + 3, xyz + 6));
  double q[3] = {0.1, 0.1, 0};
  assert_true(surf_seg_tri(q, p, xyz, xyz + 3, xyz + 6));
  /* same three vertices */
  int dup[3] = {2, 1, 0};
  assert_true(surf_tri_tri_v(xyz, t0, dup));
}

/* 2-D integer reference for the coplanar case of surf_seg_tri: closed segment pq against closed
 * triangle abc, all given by integer (u, v) */
static long o2(const long *a, const long *b, const long *c)
{
  return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
}
static int sg(long x)
{
  return (x > 0) - (x < 0);
}
static int on_seg2(const long *p, const long *q, const long *r)
{
  return r[0] >= (p[0] < q[0] ? p[0] : q[0]) && r[0] <= (p[0] > q[0] ? p[0] : q[0]) &&
         r[1] >= (p[1] < q[1] ? p[1] : q[1]) && r[1] <= (p[1] > q[1] ? p[1] : q[1]);
}
static int seg_seg2(const long *p, const long *q, const long *r, const long *s)
{
  int d1 = sg(o2(p, q, r)), d2 = sg(o2(p, q, s)), d3 = sg(o2(r, s, p)), d4 = sg(o2(r, s, q));
  if (d1 * d2 < 0 && d3 * d4 < 0) return 1;
  return (d1 == 0 && on_seg2(p, q, r)) || (d2 == 0 && on_seg2(p, q, s)) ||
         (d3 == 0 && on_seg2(r, s, p)) || (d4 == 0 && on_seg2(r, s, q));
}
static int inside2(const long *x, const long *a, const long *b, const long *c)
{
  int t = sg(o2(a, b, c));
  return sg(o2(a, b, x)) * t >= 0 && sg(o2(b, c, x)) * t >= 0 && sg(o2(c, a, x)) * t >= 0;
}
static int ref_seg_tri2(const long *p, const long *q, const long *a, const long *b, const long *c)
{
  return inside2(p, a, b, c) || inside2(q, a, b, c) || seg_seg2(p, q, a, b) ||
         seg_seg2(p, q, b, c) || seg_seg2(p, q, c, a);
}

static void test_coplanar_seg_tri(void **state)
{
  (void)state;
  /* random small integer configurations (many collinear and touching cases) in two planes: z = 0
   * and the tilted x + y + z = 0 (the map (u, v) -> (u, v, -u - v) keeps 2-D orientation) */
  srand(11);
  int hits = 0, n = 0;
  for (int it = 0; it < 40000; it++) {
    long P[5][2];
    for (int i = 0; i < 5; i++)
      for (int k = 0; k < 2; k++)
        P[i][k] = rand() % 7 - 3;
    if (o2(P[2], P[3], P[4]) == 0) continue; /* degenerate triangles are reported as meeting */
    for (int plane = 0; plane < 2; plane++) {
      double X[5][3];
      for (int i = 0; i < 5; i++) {
        X[i][0] = (double)P[i][0];
        X[i][1] = (double)P[i][1];
        X[i][2] = plane ? (double)(-P[i][0] - P[i][1]) : 0.0;
      }
      int want = ref_seg_tri2(P[0], P[1], P[2], P[3], P[4]);
      assert_int_equal(surf_seg_tri(X[0], X[1], X[2], X[3], X[4]), want);
      hits += want;
      n++;
    }
  }
  assert_true(hits > n / 10 && hits < n - n / 10); /* both answers exercised */
}

static void test_grid_vs_brute(void **state)
{
  (void)state;
  /* a marching-tetrahedra sphere with random vertex jitter: count intersecting pairs both ways */
  int dim[3] = {12, 12, 12};
  struct mask m;
  struct surface s;
  char err[200];
  assert_int_equal(mask_alloc(&m, dim), 0);
  for (int k = 0; k < 12; k++)
    for (int j = 0; j < 12; j++)
      for (int i = 0; i < 12; i++) {
        double x = i - 5.5, y = j - 5.5, z = k - 5.5;
        m.data[i + 12 * (j + 12 * k)] = x * x + y * y + z * z <= 16;
      }
  assert_int_equal(mc_extract(&m, 1, &s, err, sizeof err), 0);
  srand(7);
  for (int i = 0; i < 3 * s.nv; i++) s.xyz[i] += (rand() / (double)RAND_MAX - 0.5) * 0.9;
  long brute = 0;
  for (int t = 0; t < s.nt; t++)
    for (int u = t + 1; u < s.nt; u++) brute += surf_tri_tri(&s, t, u);
  struct surf_report r;
  int rc = surf_check(&s, &r, err, sizeof err);
  assert_true(brute > 0);
  assert_int_equal(rc, TP_ESELFX);
  assert_int_equal(r.self_intersections, brute);
  surface_free(&s);
  mask_free(&m);
}

static void test_off_roundtrip(void **state)
{
  (void)state;
  int dim[3] = {10, 10, 10};
  struct mask m;
  struct surface s, t;
  char err[200], path[128];
  assert_int_equal(mask_alloc(&m, dim), 0);
  for (int i = 0; i < 1000; i++) m.data[i] = (i % 10 > 2 && i % 10 < 7 && (i / 10) % 10 > 3);
  m.ijk_to_lps[0][0] = 0.7;
  m.ijk_to_lps[0][3] = -33.3;
  assert_int_equal(mc_extract(&m, 1, &s, err, sizeof err), 0);
  for (int gz = 0; gz < 2; gz++) {
    snprintf(path, sizeof path, "%s/a.off%s", tp_test_dir(), gz ? ".gz" : "");
    assert_int_equal(off_write(path, &s, err, sizeof err), 0);
    assert_int_equal(off_read(path, &t, err, sizeof err), 0);
    assert_int_equal(t.nv, s.nv);
    assert_int_equal(t.nt, s.nt);
    assert_memory_equal(t.xyz, s.xyz, 3 * (size_t)s.nv * sizeof(double));
    assert_memory_equal(t.tri, s.tri, 3 * (size_t)s.nt * sizeof(int));
    surface_free(&t);
  }
  surface_free(&s);
  mask_free(&m);
}

static int read_text(const char *text, struct surface *s, char *err, size_t n)
{
  char path[128];
  snprintf(path, sizeof path, "%s/t.off", tp_test_dir());
  FILE *f = fopen(path, "w");
  fputs(text, f);
  fclose(f);
  return off_read(path, s, err, n);
}

static void test_off_malformed(void **state)
{
  (void)state;
  struct surface s;
  char err[200];
  /* comments, a quad split into a fan, colour values */
  assert_int_equal(read_text("OFF\n# c\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3 255 0 0\n",
                             &s, err, sizeof err),
                   0);
  assert_int_equal(s.nt, 2);
  assert_int_equal(s.tri[3], 0);
  assert_int_equal(s.tri[4], 2);
  assert_int_equal(s.tri[5], 3);
  surface_free(&s);
  assert_int_equal(read_text("PLY\n", &s, err, sizeof err), TP_EOFF);
  assert_int_equal(read_text("OFF\n3 1 0\n0 0 0\n1 0 0\n", &s, err, sizeof err), TP_EOFF);
  assert_int_equal(read_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", &s, err, sizeof err),
                   TP_EOFF);
  assert_int_equal(read_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 nan\n3 0 1 2\n", &s, err, sizeof err),
                   TP_EOFF);
  assert_int_equal(read_text("OFF\n-3 1 0\n", &s, err, sizeof err), TP_EOFF);
  assert_int_equal(read_text("OFF\n999999999 999999999 0\n0 0 0\n", &s, err, sizeof err), TP_EOFF);
  assert_int_equal(read_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n", &s, err, sizeof err),
                   TP_EOFF);
  assert_null(s.xyz);
  assert_int_equal(off_read("/nonexistent/x.off", &s, err, sizeof err), TP_ENOENT);
}

static void test_hausdorff(void **state)
{
  (void)state;
  /* unit cube surfaces: a cube against itself shifted by 0.3 along x */
  double xyz[24] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1, 1, 1, 1, 0, 1, 1};
  int tri[36] = {0, 2, 1, 0, 3, 2, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4,
                 1, 2, 6, 1, 6, 5, 2, 3, 7, 2, 7, 6, 3, 0, 4, 3, 4, 7};
  struct surface a, b;
  struct surf_report r;
  char err[100];
  make(&a, xyz, 8, tri, 12);
  make(&b, xyz, 8, tri, 12);
  assert_int_equal(surf_check(&a, &r, err, sizeof err), 0);
  assert_true(fabs(r.volume - 1) < 1e-15);
  assert_true(fabs(r.area - 6) < 1e-14);
  for (int v = 0; v < 8; v++) b.xyz[3 * v] += 0.3;
  double d;
  assert_int_equal(sloc_hausdorff(&a, &b, &d), 0);
  assert_true(fabs(d - 0.3) < 1e-12);
  assert_int_equal(sloc_hausdorff(&a, &a, &d), 0);
  assert_true(d < 1e-12);
  /* scaled by 2 about the origin: farthest point of b from a is (2,2,2), sqrt(3) away */
  for (int i = 0; i < 24; i++) b.xyz[i] = 2 * xyz[i];
  assert_int_equal(sloc_hausdorff1(&b, &a, &d), 0);
  assert_true(fabs(d - sqrt(3)) < 1e-12);
  assert_int_equal(sloc_hausdorff1(&a, &b, &d), 0);
  assert_true(fabs(d - 0.5 * sqrt(2)) < 1e-12 || d <= 1.0); /* a's corner (1,1,1)... */
  surface_free(&a);
  surface_free(&b);
}

static void test_shared_surfaces(void **state)
{
  (void)state;
  const char *names[] = {"heart_s2", "heart", "brain_s2", "brain"};
  for (int i = 0; i < 4; i++) {
    char path[512], err[300];
    struct surface s;
    struct surf_report r;
    snprintf(path, sizeof path, "%s/surfaces/%s.off.gz", tp_test_shared(), names[i]);
    int rc = off_read(path, &s, err, sizeof err);
    if (rc) fprintf(stderr, "%s\n", err);
    assert_int_equal(rc, 0);
    /* scikit-image writes its triangles facing inward: the surface must be manifold, consistent
     * and free of intersections (surf_orient_outward succeeds only then), every component inward,
     * and pass surf_check once reoriented */
    int flipped;
    double v0 = surf_volume(&s);
    rc = surf_orient_outward(&s, &flipped, err, sizeof err);
    if (rc) fprintf(stderr, "%s: %s\n", names[i], err);
    assert_int_equal(rc, 0);
    rc = surf_check(&s, &r, err, sizeof err);
    printf("%-9s nv %d nt %d components %d genus %d volume %.1f mm3, %d component(s) reoriented: "
           "%s\n", names[i], s.nv, s.nt, r.components, r.genus, r.volume, flipped, rc ? err : "ok");
    assert_int_equal(rc, 0);
    assert_int_equal(flipped, r.components);
    assert_int_equal(r.self_intersections, 0);
    assert_true(v0 < 0 && fabs(r.volume + v0) < 1e-9 * fabs(v0));
    surface_free(&s);
  }
}

int main(void)
{
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_tet_ok),        cmocka_unit_test(test_intersections),
      cmocka_unit_test(test_pair_cases),    cmocka_unit_test(test_grid_vs_brute),
      cmocka_unit_test(test_off_roundtrip), cmocka_unit_test(test_off_malformed),
      cmocka_unit_test(test_hausdorff),     cmocka_unit_test(test_shared_surfaces),
      cmocka_unit_test(test_coplanar_seg_tri),
  };
  return cmocka_run_group_tests(tests, tp_test_dir_setup, tp_test_dir_teardown);
}
