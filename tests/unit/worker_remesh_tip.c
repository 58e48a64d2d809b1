/* Tests of remesh.c's cleanup of surface tips and thin triangles, end to end through the mesher
 * (cdt_mesh_surface with its quality stage): a sphere (a subdivided icosahedron) with one low tip
 * (a valence-3 vertex raised over the centre of one of its triangles, so that its three faces meet
 * the sphere's neighbouring triangles nearly flat but the tetrahedron on them is a sliver) is
 * meshed as it is and after remesh_surface with no passes (the cleanup alone): before, the tip's
 * tetrahedron stays below 18 degrees, since its four vertices are surface vertices the quality
 * stage may not move; after, the tip is gone, the surface is within the distance bound of the
 * input (the figures remesh_stats reports checked against sloc_hausdorff), and every dihedral
 * angle lies in [18, 160]. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "cdt.h"
#include "remesh.h"
#include "sloc.h"
#include "surf.h"
#include "tetmesh.h"
#include "tp_err.h"

struct sb { double *x; int nv, cv; int *t; int nt, ct; };
static int addv(struct sb *s, const double *p)
{
  if (s->nv == s->cv) s->x = realloc(s->x, 3 * sizeof(double) * (s->cv = s->cv ? 2 * s->cv : 64));
  memcpy(s->x + 3 * s->nv, p, 3 * sizeof(double));
  return s->nv++;
}
static void addt(struct sb *s, int a, int b, int c)
{
  if (s->nt == s->ct) s->t = realloc(s->t, 3 * sizeof(int) * (s->ct = s->ct ? 2 * s->ct : 64));
  s->t[3 * s->nt] = a;
  s->t[3 * s->nt + 1] = b;
  s->t[3 * s->nt + 2] = c;
  s->nt++;
}

/* the midpoint of a-b on the sphere of radius R, shared between the two triangles of the edge */
static int mid(struct sb *s, int *cache, int n0, int a, int b, double R)
{
  int lo = a < b ? a : b, hi = a < b ? b : a;
  for (int i = 0; i < cache[0]; i++)
    if (cache[1 + 3 * i] == lo && cache[2 + 3 * i] == hi) return cache[3 + 3 * i];
  double p[3], l = 0;
  for (int k = 0; k < 3; k++) {
    p[k] = 0.5 * (s->x[3 * a + k] + s->x[3 * b + k]);
    l += p[k] * p[k];
  }
  for (int k = 0; k < 3; k++) p[k] *= R / sqrt(l);
  int v = addv(s, p);
  assert_true(cache[0] < n0);
  cache[1 + 3 * cache[0]] = lo;
  cache[2 + 3 * cache[0]] = hi;
  cache[3 + 3 * cache[0]] = v;
  cache[0]++;
  return v;
}

/* an icosahedron of radius R subdivided `levels` times, outward */
static void icosphere(struct sb *s, double R, int levels)
{
  double g = (1 + sqrt(5)) / 2, l = sqrt(1 + g * g);
  double v[12][3] = {{-1, g, 0}, {1, g, 0}, {-1, -g, 0}, {1, -g, 0}, {0, -1, g}, {0, 1, g},
                     {0, -1, -g}, {0, 1, -g}, {g, 0, -1}, {g, 0, 1}, {-g, 0, -1}, {-g, 0, 1}};
  int f[20][3] = {{0, 11, 5}, {0, 5, 1}, {0, 1, 7}, {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                  {11, 10, 2}, {10, 7, 6}, {7, 1, 8}, {3, 9, 4}, {3, 4, 2}, {3, 2, 6}, {3, 6, 8},
                  {3, 8, 9}, {4, 9, 5}, {2, 4, 11}, {6, 2, 10}, {8, 6, 7}, {9, 8, 1}};
  for (int i = 0; i < 12; i++) {
    double p[3] = {v[i][0] * R / l, v[i][1] * R / l, v[i][2] * R / l};
    addv(s, p);
  }
  for (int i = 0; i < 20; i++) addt(s, f[i][0], f[i][1], f[i][2]);
  for (int lev = 0; lev < levels; lev++) {
    int nt = s->nt, *old = malloc(3 * sizeof(int) * (size_t)nt);
    memcpy(old, s->t, 3 * sizeof(int) * (size_t)nt);
    int n0 = 3 * nt / 2, *cache = malloc(sizeof(int) * (1 + 3 * (size_t)n0));
    cache[0] = 0;
    s->nt = 0;
    for (int t = 0; t < nt; t++) {
      int a = old[3 * t], b = old[3 * t + 1], c = old[3 * t + 2];
      int ab = mid(s, cache, n0, a, b, R), bc = mid(s, cache, n0, b, c, R), ca = mid(s, cache, n0, c, a, R);
      addt(s, a, ab, ca);
      addt(s, ab, b, bc);
      addt(s, ca, bc, c);
      addt(s, ab, bc, ca);
    }
    free(old);
    free(cache);
  }
}

/* triangle t replaced by three around a new vertex over its centroid, at the height where its
 * faces meet the triangle's plane at `deg` degrees */
static void raise_tip(struct sb *s, int t, double deg)
{
  int a = s->t[3 * t], b = s->t[3 * t + 1], c = s->t[3 * t + 2];
  const double *A = s->x + 3 * a, *B = s->x + 3 * b, *C = s->x + 3 * c;
  double cen[3], u[3], w[3], n[3];
  for (int k = 0; k < 3; k++) {
    cen[k] = (A[k] + B[k] + C[k]) / 3;
    u[k] = B[k] - A[k];
    w[k] = C[k] - A[k];
  }
  n[0] = u[1] * w[2] - u[2] * w[1];
  n[1] = u[2] * w[0] - u[0] * w[2];
  n[2] = u[0] * w[1] - u[1] * w[0];
  double nl = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  /* the centroid's distance to edge ab: twice the area over 3 |ab| */
  double inr = nl / (3 * sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]));
  double h = inr * tan(deg * M_PI / 180), p[3];
  for (int k = 0; k < 3; k++) p[k] = cen[k] + h * n[k] / nl;
  int v = addv(s, p);
  s->t[3 * t + 2] = v; /* (a b v) */
  addt(s, b, c, v);
  addt(s, c, a, v);
}

/* cdt_mesh_surface with the defaults (the quality stage aiming at [18, 160]), checked; the mesh's
 * dihedral range into lo, hi */
static void mesh(const struct surface *s, double *lo, double *hi)
{
  struct cdt_opts o;
  cdt_opts_default(&o);
  struct tetmesh m;
  struct cdt_stats st;
  struct tetmesh_report r;
  char err[256];
  int rc = cdt_mesh_surface(s, &o, &m, &st, err, sizeof err);
  if (rc) fail_msg("cdt_mesh_surface: %s (%s)", err, tp_strerror(rc));
  rc = tetmesh_check(&m, &r, err, sizeof err);
  if (rc) fail_msg("tetmesh_check: %s", err);
  assert_int_equal(st.quality_fallback, 0);
  *lo = r.min_dihedral;
  *hi = r.max_dihedral;
  print_message("  %d surface vertices, %d tets, dihedral %.2f..%.2f\n", s->nv, m.nt, *lo, *hi);
  tetmesh_free(&m);
}

static void test_low_tip(void **state)
{
  (void)state;
  struct sb b = {0};
  icosphere(&b, 10, 2); /* 320 triangles, edges about 2.2 */
  raise_tip(&b, 7, 10);
  struct surface s = {b.x, b.nv, b.t, b.nt};
  struct surf_report sr;
  char err[256];
  assert_int_equal(surf_check(&s, &sr, err, sizeof err), 0);
  double lo, hi;
  /* the remesher with no passes and its cleanup off leaves the surface as it is */
  struct remesh_opts o;
  remesh_opts_default(&o);
  o.edge = 2.2;
  o.max_dist = 0.3;
  o.passes = 0;
  o.thin = 0;
  struct surface out;
  struct remesh_stats st;
  assert_int_equal(remesh_surface(&s, &o, &out, &st, err, sizeof err), 0);
  assert_int_equal(out.nt, s.nt);
  assert_int_equal(st.tips_removed, 0);
  surface_free(&out);
  /* the cleanup: the tip removed, within the bound, and the mesh within the bar */
  remesh_opts_default(&o);
  o.edge = 2.2;
  o.max_dist = 0.3;
  o.passes = 0;
  assert_int_equal(remesh_surface(&s, &o, &out, &st, err, sizeof err), 0);
  assert_true(st.tips_removed >= 1);
  assert_true(out.nt <= s.nt - 2);
  assert_int_equal(surf_check(&out, &sr, err, sizeof err), 0);
  assert_int_equal(sr.components, 1);
  assert_int_equal(sr.genus, 0);
  double hd;
  assert_int_equal(sloc_hausdorff(&out, &s, &hd), 0);
  assert_true(hd == st.dist_max);
  assert_true(hd <= o.max_dist && hd > 0);
  assert_true(st.dist_mean > 0 && st.dist_mean <= hd);
  print_message("  cleanup: %ld tips removed, %ld operations, distance max %.3f mean %.4f\n",
                st.tips_removed, st.cleanups, st.dist_max, st.dist_mean);
  mesh(&out, &lo, &hi);
  assert_true(lo >= 18 && hi <= 160);
  surface_free(&out);
  free(b.x);
  free(b.t);
}

/* a closed box on the grid xs x ys x zs (each face's quads split along the diagonal that misses
 * their lower corner, outward), so that the corner at the origin is a tip of valence 3 */
static void box(struct sb *b, const double *xs, int nx, const double *ys, int ny, const double *zs, int nz)
{
  int n[3] = {nx, ny, nz};
  /* vertices by their integer coordinates; only the boundary ones exist */
  int *id = malloc(sizeof(int) * (size_t)nx * ny * nz);
  for (int k = 0; k < nz; k++)
    for (int j = 0; j < ny; j++)
      for (int i = 0; i < nx; i++) {
        int on = i == 0 || j == 0 || k == 0 || i == nx - 1 || j == ny - 1 || k == nz - 1;
        double p[3] = {xs[i], ys[j], zs[k]};
        id[i + nx * (j + ny * k)] = on ? addv(b, p) : -1;
      }
  for (int axis = 0; axis < 3; axis++)
    for (int side = 0; side < 2; side++) {
      int u = (axis + 1) % 3, w = (axis + 2) % 3, c[3];
      c[axis] = side ? n[axis] - 1 : 0;
      for (int a = 0; a + 1 < n[u]; a++)
        for (int e = 0; e + 1 < n[w]; e++) {
          int q[4], uu[4] = {a, a + 1, a + 1, a}, ww[4] = {e, e, e + 1, e + 1};
          for (int h = 0; h < 4; h++) {
            c[u] = uu[h];
            c[w] = ww[h];
            q[h] = id[c[0] + nx * (c[1] + ny * c[2])];
          }
          /* (u, w, axis) is right-handed: q runs counter-clockwise seen from +axis, so the
           * outward side is +axis on side 1 and -axis on side 0 */
          if (side) {
            addt(b, q[0], q[1], q[3]);
            addt(b, q[1], q[2], q[3]);
          } else {
            addt(b, q[0], q[3], q[1]);
            addt(b, q[1], q[3], q[2]);
          }
        }
    }
  free(id);
}

/* edge a-b of the surface split at p: each triangle running it becomes two */
static void split_edge(struct sb *b, int a, int c, const double *p)
{
  int v = addv(b, p), nt = b->nt;
  for (int t = 0; t < nt; t++)
    for (int k = 0; k < 3; k++) {
      int *f = b->t + 3 * t, x = f[k], y = f[(k + 1) % 3], z = f[(k + 2) % 3];
      if ((x == a && y == c) || (x == c && y == a)) {
        f[0] = x;
        f[1] = v;
        f[2] = z;
        addt(b, v, y, z);
        break;
      }
    }
}

/* A corner tip: a box on a 2 mm grid whose corner at the origin has valence 3, its edge along x
 * split at 0.05 mm: the corner's three faces force the tetrahedron on them, flat at its far edge,
 * and the quality stage, which moves no surface vertex (its subface split reaches 18 degrees on a
 * split at 0.1 mm, not at 0.05), ends below 18 degrees there; removing the tip moves the surface
 * by 0.05 mm (the corner's distance to the plane of its three neighbours), within the bound of 0.45 */
static void test_corner_tip(void **state)
{
  (void)state;
  double xs[] = {0, 2, 4, 6, 8};
  struct sb b = {0};
  box(&b, xs, 5, xs, 5, xs, 5);
  double p[3] = {0.05, 0, 0};
  split_edge(&b, 0, 1, p); /* vertex 0 the origin, 1 at (2, 0, 0) */
  struct surface s = {b.x, b.nv, b.t, b.nt};
  struct surf_report sr;
  char err[256];
  assert_int_equal(surf_check(&s, &sr, err, sizeof err), 0);
  assert_true(fabs(sr.volume - 512) < 1e-9);
  double lo, hi;
  mesh(&s, &lo, &hi);
  assert_true(lo < 18);
  struct remesh_opts o;
  remesh_opts_default(&o);
  o.edge = 2.2;
  o.max_dist = 0.45;
  o.passes = 0;
  struct surface out;
  struct remesh_stats st;
  assert_int_equal(remesh_surface(&s, &o, &out, &st, err, sizeof err), 0);
  print_message("  cleanup: %ld tips, %ld ears, %ld operations, distance max %.3f mean %.4f\n",
                st.tips_removed, st.ears_cut, st.cleanups, st.dist_max, st.dist_mean);
  assert_true(st.tips_removed >= 1);
  assert_int_equal(surf_check(&out, &sr, err, sizeof err), 0);
  assert_int_equal(sr.components, 1);
  assert_int_equal(sr.genus, 0);
  double hd;
  assert_int_equal(sloc_hausdorff(&out, &s, &hd), 0);
  assert_true(hd == st.dist_max && hd <= o.max_dist);
  mesh(&out, &lo, &hi);
  assert_true(lo >= 18 && hi <= 160);
  surface_free(&out);
  free(b.x);
  free(b.t);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_low_tip),
      cmocka_unit_test(test_corner_tip),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
