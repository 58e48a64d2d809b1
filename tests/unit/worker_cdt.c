/* Tests of worker/mesh/cdt.c (boundary recovery and colouring, no quality stage) and, with the
 * quality stage, the whole of cdt_mesh_surface: a cube (subdivided faces: coplanar, cospherical
 * points), a torus (a handle), two nested spheres (a hollow ball: the inner shell faces inward),
 * two disjoint cubes (components). Every mesh is checked: tetmesh_check (positive orientation,
 * conformity, closed oriented boundary, flags, volume = boundary volume), boundary area and
 * enclosed volume equal to the input's to 1e-9 relative (the boundary is the input surface or a
 * subdivision of it), every input vertex kept, and the quality bars (every dihedral angle in
 * 15..160 degrees) when the quality stage ran; a sliver between two apexes is removed by a flip;
 * a vertex of the mr-brain CSF surface where the surface pleats is recovered. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "cdt.h"
#include "surf.h"
#include "tetmesh.h"
#include "tp_err.h"

struct sb { double *x; int nv, cv; int *t; int nt, ct; };
static int addv(struct sb *s, double x, double y, double z)
{
  if (s->nv == s->cv) s->x = realloc(s->x, 3 * sizeof(double) * (s->cv = s->cv ? 2 * s->cv : 64));
  s->x[3 * s->nv] = x;
  s->x[3 * s->nv + 1] = y;
  s->x[3 * s->nv + 2] = z;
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
static struct surface to_surf(struct sb *s)
{
  struct surface r = {s->x, s->nv, s->t, s->nt};
  return r;
}

/* a (u,v) grid surface closed in u and v (torus) or a UV sphere, outward when sign = 1 */
static void torus(struct sb *s, double R, double r, int nu, int nv, double cx)
{
  int base = s->nv;
  for (int i = 0; i < nu; i++)
    for (int j = 0; j < nv; j++) {
      double u = 2 * M_PI * i / nu, v = 2 * M_PI * j / nv;
      addv(s, cx + (R + r * cos(v)) * cos(u), (R + r * cos(v)) * sin(u), r * sin(v));
    }
  for (int i = 0; i < nu; i++)
    for (int j = 0; j < nv; j++) {
      int a = base + i * nv + j, b = base + ((i + 1) % nu) * nv + j,
          c = base + ((i + 1) % nu) * nv + (j + 1) % nv, d = base + i * nv + (j + 1) % nv;
      addt(s, a, b, c);
      addt(s, a, c, d);
    }
}
static void sphere(struct sb *s, double r, int n, int outward)
{
  int base = s->nv;
  int top = addv(s, 0, 0, r);
  for (int i = 1; i < n; i++)
    for (int j = 0; j < 2 * n; j++) {
      double th = M_PI * i / n, ph = M_PI * j / n;
      addv(s, r * sin(th) * cos(ph), r * sin(th) * sin(ph), r * cos(th));
    }
  int bot = addv(s, 0, 0, -r);
#define RING(i, j) (base + 1 + ((i)-1) * 2 * n + ((j) % (2 * n)))
  for (int j = 0; j < 2 * n; j++) {
    if (outward) addt(s, top, RING(1, j), RING(1, j + 1));
    else addt(s, top, RING(1, j + 1), RING(1, j));
    if (outward) addt(s, bot, RING(n - 1, j + 1), RING(n - 1, j));
    else addt(s, bot, RING(n - 1, j), RING(n - 1, j + 1));
  }
  for (int i = 1; i < n - 1; i++)
    for (int j = 0; j < 2 * n; j++) {
      int a = RING(i, j), b = RING(i + 1, j), c = RING(i + 1, j + 1), d = RING(i, j + 1);
      if (outward) {
        addt(s, a, b, c);
        addt(s, a, c, d);
      } else {
        addt(s, a, c, b);
        addt(s, a, d, c);
      }
    }
#undef RING
}
/* cube [o, o+L]^3 with each face an n x n grid of squares split into triangles */
static void cube(struct sb *s, double ox, double L, int n)
{
  for (int f = 0; f < 6; f++) {
    int ax = f / 2, hi = f % 2, u = (ax + 1) % 3, w = (ax + 2) % 3;
    int base = s->nv;
    for (int i = 0; i <= n; i++)
      for (int j = 0; j <= n; j++) {
        double p[3];
        p[ax] = hi ? L : 0;
        p[u] = L * i / n;
        p[w] = L * j / n;
        addv(s, p[0] + ox, p[1], p[2]);
      }
    for (int i = 0; i < n; i++)
      for (int j = 0; j < n; j++) {
        int a = base + i * (n + 1) + j, b = a + n + 1, c = b + 1, d = a + 1;
        /* (u, w, ax) is right-handed; the outward normal is +ax on the high face */
        if (hi) {
          addt(s, a, b, c);
          addt(s, a, c, d);
        } else {
          addt(s, a, c, b);
          addt(s, a, d, c);
        }
      }
  }
  /* merge the duplicated edge vertices */
  int *map = malloc(sizeof(int) * s->nv);
  for (int i = 0; i < s->nv; i++) {
    map[i] = i;
    for (int j = 0; j < i; j++)
      if (map[j] == j && !memcmp(s->x + 3 * i, s->x + 3 * j, 3 * sizeof(double))) {
        map[i] = j;
        break;
      }
  }
  int *nid = malloc(sizeof(int) * s->nv), k = 0;
  for (int i = 0; i < s->nv; i++)
    if (map[i] == i) {
      nid[i] = k;
      memmove(s->x + 3 * k, s->x + 3 * i, 3 * sizeof(double));
      k++;
    }
  for (int i = 0; i < 3 * s->nt; i++) s->t[i] = nid[map[s->t[i]]];
  s->nv = k;
  free(map);
  free(nid);
}

static double area(const double *xyz, const int *t, int nt)
{
  double A = 0;
  for (int i = 0; i < nt; i++) {
    const double *a = xyz + 3 * t[3 * i], *b = xyz + 3 * t[3 * i + 1], *c = xyz + 3 * t[3 * i + 2];
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double n[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
    A += 0.5 * sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  }
  return A;
}

static double last_max; /* the largest dihedral angle of the last mesh_and_check */
static struct cdt_stats last_st;

static double mesh_and_check(struct sb *b, int quality, double *vol_out)
{
  struct surface s = to_surf(b);
  struct cdt_opts o;
  cdt_opts_default(&o);
  o.quality = quality;
  struct tetmesh m;
  struct cdt_stats st;
  char err[256];
  int rc = cdt_mesh_surface(&s, &o, &m, &st, err, sizeof err);
  if (rc) fail_msg("cdt_mesh_surface: %s (%s)", err, tp_strerror(rc));
  struct tetmesh_report r;
  rc = tetmesh_check(&m, &r, err, sizeof err);
  if (rc) fail_msg("tetmesh_check: %s", err);
  double v_in = surf_volume(&s);
  assert_true(fabs(r.volume - v_in) <= 1e-9 * fabs(v_in));
  struct surface bs;
  assert_int_equal(tetmesh_boundary(&m, &bs), 0);
  double a_in = area(s.xyz, s.tri, s.nt), a_out = area(bs.xyz, bs.tri, bs.nt);
  assert_true(fabs(a_in - a_out) <= 1e-9 * a_in);
  assert_true(bs.nt >= s.nt);
  /* every input vertex is a mesh vertex on the boundary */
  int kept = 0;
  for (int i = 0; i < s.nv; i++)
    for (int j = 0; j < m.nv; j++)
      if (!memcmp(s.xyz + 3 * i, m.xyz + 3 * j, 3 * sizeof(double))) {
        kept += m.boundary[j] == 1;
        break;
      }
  assert_int_equal(kept, s.nv);
  for (int t = 0; t < m.nt; t++) assert_int_equal(m.region[t], 1);
  if (quality) { /* the stage ran (no fallback); its own figures agree with the independent check */
    assert_int_equal(st.quality_fallback, 0);
    assert_true(fabs(st.min_dihedral - r.min_dihedral) < 1e-6);
  }
  print_message("  %d input vertices, %d tets, steiner %d (surface %d), dihedral %.1f..%.1f\n",
                s.nv, m.nt, st.steiner, st.steiner_surface, r.min_dihedral, r.max_dihedral);
  if (vol_out) *vol_out = r.volume;
  last_max = r.max_dihedral;
  last_st = st;
  surface_free(&bs);
  tetmesh_free(&m);
  return r.min_dihedral;
}

static void test_cube(void **state)
{
  (void)state;
  struct sb b = {0};
  cube(&b, 0, 2.0, 4);
  double v;
  mesh_and_check(&b, 0, &v);
  assert_true(fabs(v - 8.0) < 1e-9 * 8);
  free(b.x);
  free(b.t);
}

static void test_torus(void **state)
{
  (void)state;
  struct sb b = {0};
  torus(&b, 3.0, 1.0, 24, 12, 0);
  mesh_and_check(&b, 0, NULL);
  free(b.x);
  free(b.t);
}

static void test_nested_spheres(void **state)
{
  (void)state;
  struct sb b = {0};
  sphere(&b, 2.0, 12, 1);
  sphere(&b, 1.0, 8, 0);
  struct surface s = to_surf(&b);
  double vin = surf_volume(&s);
  assert_true(vin > 0 && vin < 4.0 / 3 * M_PI * 8);
  mesh_and_check(&b, 0, NULL);
  free(b.x);
  free(b.t);
}

static void test_components(void **state)
{
  (void)state;
  struct sb b = {0};
  cube(&b, 0, 1.0, 2);
  int n0 = b.nv;
  struct sb c = {0};
  cube(&c, 3.0, 1.5, 3);
  for (int i = 0; i < c.nv; i++) addv(&b, c.x[3 * i], c.x[3 * i + 1], c.x[3 * i + 2]);
  for (int i = 0; i < c.nt; i++) addt(&b, c.t[3 * i] + n0, c.t[3 * i + 1] + n0, c.t[3 * i + 2] + n0);
  double v;
  mesh_and_check(&b, 0, &v);
  assert_true(fabs(v - (1.0 + 1.5 * 1.5 * 1.5)) < 1e-9 * v);
  free(b.x);
  free(b.t);
  free(c.x);
  free(c.t);
}

static void test_bad_inputs(void **state)
{
  (void)state;
  struct sb b = {0};
  sphere(&b, 1.0, 6, 0); /* inward-facing only */
  struct surface s = to_surf(&b);
  struct cdt_opts o;
  cdt_opts_default(&o);
  o.quality = 0;
  struct tetmesh m;
  char err[256];
  assert_int_equal(cdt_mesh_surface(&s, &o, &m, NULL, err, sizeof err), TP_ESURFACE);
  s.nt -= 2; /* open */
  assert_int_equal(cdt_mesh_surface(&s, &o, &m, NULL, err, sizeof err), TP_ESURFACE);
  free(b.x);
  free(b.t);
}

/* the quality stage keeps every validity property and reaches the project's bars, every dihedral
 * angle in 15..160 degrees (the recovery-only meshes of the same surfaces have angles near 0 and
 * 180), on a torus, a hollow ball (two nested spheres), a subdivided cube and two disjoint cubes
 * (the stage works on the inside tets alone: the torus's hole, the ball's cavity and the space
 * between the cubes are outside tets, dropped before it) */
static void test_quality(void **state)
{
  (void)state;
  struct sb b = {0};
  torus(&b, 3.0, 1.0, 32, 14, 0);
  double q0 = mesh_and_check(&b, 0, NULL), q1 = mesh_and_check(&b, 1, NULL);
  assert_true(q0 < 5);
  assert_true(q1 >= 15 && last_max <= 160);
  free(b.x);
  free(b.t);
  struct sb c = {0};
  sphere(&c, 2.0, 12, 1);
  sphere(&c, 1.0, 8, 0);
  q0 = mesh_and_check(&c, 0, NULL);
  q1 = mesh_and_check(&c, 1, NULL);
  assert_true(q1 >= 15 && last_max <= 160);
  free(c.x);
  free(c.t);
  struct sb e = {0};
  cube(&e, 0, 2.0, 5);
  q0 = mesh_and_check(&e, 0, NULL);
  q1 = mesh_and_check(&e, 1, NULL);
  assert_true(q1 >= 15 && last_max <= 160);
  free(e.x);
  free(e.t);
  struct sb g = {0}, h = {0};
  cube(&g, 0, 1.0, 3);
  cube(&h, 2.5, 1.5, 4);
  int n0 = g.nv;
  for (int i = 0; i < h.nv; i++) addv(&g, h.x[3 * i], h.x[3 * i + 1], h.x[3 * i + 2]);
  for (int i = 0; i < h.nt; i++) addt(&g, h.t[3 * i] + n0, h.t[3 * i + 1] + n0, h.t[3 * i + 2] + n0);
  double v;
  q1 = mesh_and_check(&g, 1, &v);
  assert_true(q1 >= 15 && last_max <= 160);
  assert_true(fabs(v - (1.0 + 1.5 * 1.5 * 1.5)) < 1e-9 * v);
  free(g.x);
  free(g.t);
  free(h.x);
  free(h.t);
}

/* The classic sliver between two apexes: an octahedron whose equator is bent (corners at heights
 * +h, -h, +h, -h). Its Delaunay mesh is the flat equatorial tet e0 e1 e2 e3 plus two tets on each
 * side, every face already a recovered one, so refinement has nothing to do; the sliver's four
 * neighbours pair up on the two apexes (the paper's case (1)), and the improvement stage removes it
 * by a local reconnection: the 3-2 flip of the ridge e0-e2, leaving the four tets around e1-e3,
 * no point added. */
static void test_sliver_flip(void **state)
{
  (void)state;
  struct sb b = {0};
  double h = 0.02, T = 1.5;
  int e0 = addv(&b, 1, 0, h), e1 = addv(&b, 0, 1, -h), e2 = addv(&b, -1, 0, h),
      e3 = addv(&b, 0, -1, -h), top = addv(&b, 0, 0, T), bot = addv(&b, 0, 0, -T);
  int eq[4] = {e0, e1, e2, e3};
  for (int k = 0; k < 4; k++) { /* e0..e3 counter-clockwise seen from the top */
    addt(&b, top, eq[k], eq[(k + 1) % 4]);
    addt(&b, bot, eq[(k + 1) % 4], eq[k]);
  }
  struct surface s = to_surf(&b);
  assert_true(surf_volume(&s) > 0);
  double q0 = mesh_and_check(&b, 0, NULL);
  assert_true(q0 < 5); /* the sliver is there without the quality stage */
  assert_int_equal(last_st.nt, 5);
  double q1 = mesh_and_check(&b, 1, NULL);
  assert_true(q1 >= 15 && last_max <= 160);
  assert_true(last_st.slivers_flipped >= 1);
  assert_int_equal(last_st.steiner, 0);
  assert_int_equal(last_st.nt, 4);
  free(b.x);
  free(b.t);
}

/* A pleated vertex: the 20 triangles around one vertex of the remeshed CSF surface of the shared
 * MR brain (`mesh --profile mr-brain --label 1`; vertex 7 here), their outer polygon joined to a
 * point 20 mm below, as cdt_mesh_surface got them (a closed surface that surf_check passes). The
 * surface folds around the vertex at 36-70 degrees between neighbouring triangles, and recovery
 * failed there with TP_ERECOVER ("no progress": a split point on an existing vertex, the shells
 * around the vertex halved to 1e-13 mm); Ruppert's rule for facet-interior edges very near a facet
 * edge (cdt.c, split_edge) recovers it. */
static void test_pleated_vertex(void **state)
{
  (void)state;
  static const double xyz[] = {
      43.467780425354825, 69.549414797632451, 15.344548906822805,
      43.491809921839163, 70.849322768606314, 17.023611534770698,
      42.644069179576718, 70.609791840823661, 15.930690495991898,
      42.770045577194423, 69.424329058635649, 16.353686972534586,
      43.471329393573654, 68.855353422251611, 16.079814546590605,
      45.565875062549452, 68.405039539291906, 16.474334029319863,
      44.221256833812362, 70.878962191431441, 17.640837032745086,
      44.618309962532585, 69.785030420266025, 16.963282152427851,
      43.710305045560062, 69.471183555121968, 17.475902728365323,
      44.74839447832224, 68.508651336044878, 17.475110194025071,
      43.075987900902412, 68.831901558388893, 17.084669431116268,
      46.115200363178744, 68.634388033844175, 17.509685392918193,
      43.712895973583194, 67.854613499715924, 16.59710514192567,
      42.578455508494699, 69.926487154662553, 17.441416195452486,
      44.721378674260407, 69.580327972865106, 18.383925770039866,
      43.55392535692765, 69.68495435026702, 18.04011900140171,
      46.18878917918893, 69.705158494895031, 18.516029557201247,
      45.857849142450668, 68.731282783185108, 18.495348572957749,
      44.589153659529984, 68.64273421280086, 18.168029594409745,
      43.958669339014676, 68.868420972692149, 18.109001775422211,
      35.45377313841626, 61.490232341631476, 33.463546528086013,
  };
  static const int tri[] = {
      0, 7, 4, 3, 7, 0, 13, 7, 3, 13, 2, 7, 4, 7, 10, 12, 10, 7, 12, 7, 5, 15, 7, 8, 15, 6, 7,
      9, 7, 19, 18, 19, 7, 18, 7, 11, 7, 16, 17, 14, 16, 7, 7, 2, 1, 7, 9, 5, 6, 14, 7, 7, 17, 11,
      1, 8, 7, 0, 4, 20, 3, 0, 20, 13, 3, 20, 2, 13, 20, 4, 10, 20, 10, 12, 20, 12, 5, 20,
      15, 8, 20, 6, 15, 20, 9, 19, 20, 19, 18, 20, 18, 11, 20, 17, 16, 20, 16, 14, 20, 1, 2, 20,
      5, 9, 20, 14, 6, 20, 11, 17, 20, 8, 1, 20,
  };
  struct sb b = {0};
  for (int i = 0; i < (int)(sizeof xyz / sizeof xyz[0]) / 3; i++)
    addv(&b, xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
  for (int i = 0; i < (int)(sizeof tri / sizeof tri[0]) / 3; i++)
    addt(&b, tri[3 * i], tri[3 * i + 1], tri[3 * i + 2]);
  assert_int_equal(b.nv, 21);
  assert_int_equal(b.nt, 38);
  struct surface s = to_surf(&b);
  struct surf_report sr;
  char err[256];
  assert_int_equal(surf_check(&s, &sr, err, sizeof err), 0);
  mesh_and_check(&b, 0, NULL);
  mesh_and_check(&b, 1, NULL); /* and with the quality stage (no fallback) */
  free(b.x);
  free(b.t);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_cube),           cmocka_unit_test(test_torus),
      cmocka_unit_test(test_nested_spheres), cmocka_unit_test(test_components),
      cmocka_unit_test(test_bad_inputs),     cmocka_unit_test(test_quality),
      cmocka_unit_test(test_sliver_flip),    cmocka_unit_test(test_pleated_vertex),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
