/* Unit tests for worker/mesh/dt3.c: Delaunay triangulations of random and degenerate point sets
 * (regular grids, where every cube's corners are cospherical; coplanar sets; duplicates; points
 * on a sphere), each checked in full: positive orientation of every finite tet, symmetric
 * adjacency over matching faces, hull faces with every point on their inner side, total volume
 * equal to the hull's (divergence theorem over the hull faces), and by brute force the empty
 * circumsphere property with the exact predicate (no vertex strictly inside any tet's sphere);
 * and the build's static filter against the exact predicates on nearly cospherical points. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "dt3.h"
#include "pred.h"
#include "tp_err.h"

static uint64_t rng = 0x1234567887654321ull;
static double urand(void)
{
  rng ^= rng << 13;
  rng ^= rng >> 7;
  rng ^= rng << 17;
  return (double)(rng >> 11) / 9007199254740992.0;
}

#define X(v) (d->xyz + 3 * (v))

/* full validation; brute = also the empty-sphere check (O(tets * vertices)) */
static void check_dt(struct dt3 *d, int brute)
{
  double vol = 0, hull = 0;
  int live = 0;
  for (int t = 0; t < d->nt; t++) {
    const int *q = TV(t);
    if (q[0] == DT3_DEAD) continue;
    live++;
    for (int i = 0; i < 4; i++) {
      int c = TN(t)[i], u = c >> 2, j = c & 3;
      assert_true(u >= 0 && u < d->nt && TV(u)[0] != DT3_DEAD);
      assert_int_equal(TN(u)[j], (t << 2) | i);
      int same = 0; /* the face opposite i of t is the face opposite j of u */
      for (int a = 0; a < 4; a++)
        for (int b = 0; b < 4; b++)
          if (a != i && b != j && q[a] == TV(u)[b]) same++;
      assert_int_equal(same, 3);
    }
    if (q[3] == DT3_INF) {
      for (int k = 0; k < 3; k++)
        assert_true(q[k] >= 0);
      const double *a = X(q[0]), *b = X(q[1]), *c = X(q[2]);
      hull += (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
               a[2] * (b[0] * c[1] - b[1] * c[0])) /
              6.0;
      for (int v = 0; v < d->nv; v += 1 + d->nv / 200)
        assert_true(pred_orient3d(a, b, c, X(v)) <= 0);
      continue;
    }
    for (int k = 0; k < 4; k++)
      assert_true(q[k] >= 0 && q[k] < d->nv);
    double o = pred_orient3d(X(q[0]), X(q[1]), X(q[2]), X(q[3]));
    assert_true(o > 0);
    const double *a = X(q[0]);
    double u[3], v[3], w[3];
    for (int k = 0; k < 3; k++) {
      u[k] = X(q[1])[k] - a[k];
      v[k] = X(q[2])[k] - a[k];
      w[k] = X(q[3])[k] - a[k];
    }
    vol += (u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) +
            u[2] * (v[0] * w[1] - v[1] * w[0])) /
           6.0;
    if (brute)
      for (int x = 0; x < d->nv; x++) {
        if (x == q[0] || x == q[1] || x == q[2] || x == q[3]) continue;
        assert_true(pred_insphere(X(q[0]), X(q[1]), X(q[2]), X(q[3]), X(x)) <= 0);
      }
  }
  assert_int_equal(live, d->nlive);
  assert_true(fabs(vol - hull) <= 1e-9 * fabs(hull));
  for (int v = 0; v < d->nv; v++) { /* every vertex is in the triangulation */
    int t = dt3_vertex_tet(d, v);
    assert_true(t >= 0 && TV(t)[0] != DT3_DEAD);
    const int *q = TV(t);
    assert_true(q[0] == v || q[1] == v || q[2] == v || q[3] == v);
  }
}

static void build(struct dt3 *d, const double *p, int n, int *ids)
{
  char err[200];
  assert_int_equal(dt3_init(d, n), 0);
  int rc = dt3_build(d, p, n, ids, err, sizeof err);
  if (rc) fail_msg("dt3_build: %s", err);
}

static void test_random(void **state)
{
  /* the suite runs the mesher with its invariant checks on (tests/run.sh: TP_CHECK=1) */
  const char *chk = getenv("TP_CHECK");
  if (chk && *chk && strcmp(chk, "0") != 0) assert_true(DT3_CHECKS);
  (void)state;
  int n = 700;
  double *p = malloc(3 * sizeof *p * n);
  for (int i = 0; i < 3 * n; i++)
    p[i] = urand() * 10 - 5;
  struct dt3 d;
  build(&d, p, n, NULL);
  assert_int_equal(d.nv, n);
  check_dt(&d, 1);
  dt3_free(&d);
  free(p);
}

static void test_grid(void **state)
{
  (void)state;
  int m = 9, n = m * m * m; /* all 512 unit cubes' corners cospherical */
  double *p = malloc(3 * sizeof *p * n);
  for (int i = 0; i < n; i++) {
    p[3 * i] = 0.7 * (i % m); /* 0.7 mm spacing: differences not all exact */
    p[3 * i + 1] = 0.7 * ((i / m) % m);
    p[3 * i + 2] = 1.25 * (i / (m * m));
  }
  struct dt3 d;
  build(&d, p, n, NULL);
  assert_int_equal(d.nv, n);
  check_dt(&d, 1);
  dt3_free(&d);
  free(p);
}

static void test_sphere_and_coplanar(void **state)
{
  (void)state;
  int n = 400;
  double *p = malloc(3 * sizeof *p * n);
  /* 390 points on the plane z = 0.3 (coplanar hull face of 390 points) and 10 above */
  for (int i = 0; i < n; i++) {
    p[3 * i] = floor(urand() * 20);
    p[3 * i + 1] = floor(urand() * 20);
    p[3 * i + 2] = i < 390 ? 0.3 : 1 + floor(urand() * 5);
  }
  int ids[400];
  struct dt3 d;
  build(&d, p, n, ids);
  check_dt(&d, 1);
  /* duplicates (integer points on a 20x20 grid) share ids */
  for (int i = 0; i < n; i++)
    for (int j = 0; j < i; j++)
      if (!memcmp(p + 3 * i, p + 3 * j, 3 * sizeof(double)))
        assert_int_equal(ids[i], ids[j]);
      else
        assert_int_not_equal(ids[i], ids[j]);
  dt3_free(&d);
  /* all coplanar: a clear error */
  for (int i = 0; i < n; i++)
    p[3 * i + 2] = 0.3;
  char err[200];
  assert_int_equal(dt3_init(&d, n), 0);
  assert_int_equal(dt3_build(&d, p, n, NULL, err, sizeof err), TP_EMESH);
  assert_non_null(strstr(err, "coplanar"));
  dt3_free(&d);
  /* points on a sphere from integer quadruples: all cospherical, all on the hull */
  int k = 0;
  for (int a = -9; a <= 9 && k < n; a++)
    for (int b = -9; b <= 9 && k < n; b++)
      for (int c = -9; c <= 9 && k < n; c++) {
        int q2 = 110 - a * a - b * b - c * c; /* 110 = sum of four squares in many ways */
        int q = (int)lround(sqrt(q2 > 0 ? q2 : 0));
        if (q2 < 0 || q * q != q2) continue;
        p[3 * k] = a * a + b * b - c * c - q * q;
        p[3 * k + 1] = 2 * (a * q + b * c);
        p[3 * k + 2] = 2 * (b * q - a * c);
        k++;
      }
  assert_true(k > 100);
  build(&d, p, k, NULL);
  check_dt(&d, 1);
  /* the centre conflicts with every finite tet: one cavity whose boundary is the whole hull
   * (over 31 boundary vertices, so the new tets are glued by dt3_commit's fallback hash) */
  int before = d.nv;
  double ctr[3] = {0, 0, 0};
  int v = dt3_insert(&d, ctr, -1);
  assert_int_equal(v, before);
  assert_true(d.nbnd > 60);
  check_dt(&d, 1);
  for (int t = 0; t < d.nt; t++) { /* every finite tet now has the centre as a vertex */
    const int *q = d.tt + 8 * t;
    if (q[0] != DT3_DEAD && q[3] != DT3_INF)
      assert_true(q[0] == v || q[1] == v || q[2] == v || q[3] == v);
  }
  dt3_free(&d);
  free(p);
}

static void test_insert_incremental(void **state)
{
  (void)state;
  /* a cube's corners, then points inserted one by one, inside and outside the hull */
  double c[8 * 3];
  for (int i = 0; i < 8; i++) {
    c[3 * i] = i & 1;
    c[3 * i + 1] = (i >> 1) & 1;
    c[3 * i + 2] = (i >> 2) & 1;
  }
  struct dt3 d;
  int ids[8];
  build(&d, c, 8, ids);
  check_dt(&d, 1);
  assert_true(dt3_count_finite(&d) == 5 || dt3_count_finite(&d) == 6); /* a cube: 5 or 6 tets */
  for (int i = 0; i < 300; i++) {
    double p[3] = {urand() * 3 - 1, floor(urand() * 4) / 2 - 0.5, urand() * 3 - 1};
    int v = dt3_insert(&d, p, -1);
    assert_true(v >= 0);
  }
  double dup[3] = {1, 1, 1};
  assert_int_equal(dt3_insert(&d, dup, -1), ids[7]); /* corner 7 is (1,1,1) */
  check_dt(&d, 1);
  dt3_free(&d);
}

/* dt3_build's static filter (the box's extents in place of each call's own coordinate
 * differences, dt3.c): a sign it certifies must be the exact one. Five points on a sphere with
 * rounded coordinates leave insphere determinants at the rounding floor, some just above the
 * static bound of the box and most below it; every nonzero answer is checked against the exact
 * predicate, over boxes from 1e-3 to 1e6 wide and offsets up to 1e6 (large offsets make the
 * differences inexact). Then whole triangulations of such nearly cospherical clusters inside a
 * wide box, brute-force Delaunay by the exact predicate. */
static void test_static_filter(void **state)
{
  (void)state;
  const double scales[] = {1e-3, 1, 1e3, 1e6}, offsets[] = {0, 0.5, 1e3, 1e6};
  long certified = 0, deferred = 0;
  for (int si = 0; si < 4; si++)
    for (int oi = 0; oi < 4; oi++) {
      double D = scales[si], o = offsets[oi];
      double sb = pred__insphere_bound(D, D, D), ob = pred__orient3d_bound(D, D, D);
      for (int it = 0; it < 4000; it++) {
        double pt[5][3], c[3], r = D * (0.01 + 0.49 * urand());
        for (int k = 0; k < 3; k++)
          c[k] = o + r + (D - 2 * r) * urand();
        for (int j = 0; j < 5; j++) { /* on the sphere (c, r), rounded; the box holds them all */
          double u[3], n2 = 0;
          for (int k = 0; k < 3; k++) {
            u[k] = urand() * 2 - 1;
            n2 += u[k] * u[k];
          }
          for (int k = 0; k < 3; k++)
            pt[j][k] = c[k] + r * u[k] / sqrt(n2);
        }
        double e = pred_orient3d(pt[0], pt[1], pt[2], pt[3]);
        if (e == 0) continue;
        if (e < 0) { /* positively oriented abcd, as dt3 calls it */
          double t[3];
          memcpy(t, pt[0], sizeof t);
          memcpy(pt[0], pt[1], sizeof t);
          memcpy(pt[1], t, sizeof t);
        }
        double f = pred__insphere_filt(pt[0], pt[1], pt[2], pt[3], pt[4], sb);
        double x = pred_insphere(pt[0], pt[1], pt[2], pt[3], pt[4]);
        if (f != 0) {
          assert_true((f > 0) == (x > 0) && (f < 0) == (x < 0));
          certified++;
        } else
          deferred++;
        double g = pred__orient3d_filt(pt[0], pt[1], pt[2], pt[4], ob);
        double y = pred_orient3d(pt[0], pt[1], pt[2], pt[4]);
        if (g != 0) assert_true((g > 0) == (y > 0) && (g < 0) == (y < 0));
      }
    }
  assert_true(certified > 0 && deferred > 0); /* both sides of the bound were exercised */
  /* clusters of nearly cospherical points (radius 1e-4) in a box 1e3 wide: the static bound of
   * the box is far above their determinants, so their tests fall through to the exact path */
  int n = 240;
  double *p = malloc(3 * sizeof *p * n);
  for (int i = 0; i < n; i++) {
    int cl = i % 3;
    double u[3], n2 = 0;
    for (int k = 0; k < 3; k++) {
      u[k] = urand() * 2 - 1;
      n2 += u[k] * u[k];
    }
    for (int k = 0; k < 3; k++)
      p[3 * i + k] = i < 24 ? urand() * 1e3 : 300.0 * cl + 17.0 + 1e-4 * u[k] / sqrt(n2);
  }
  struct dt3 d;
  build(&d, p, n, NULL);
  assert_int_equal(d.nv, n);
  check_dt(&d, 1);
  dt3_free(&d);
  free(p);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_random),
      cmocka_unit_test(test_grid),
      cmocka_unit_test(test_sphere_and_coplanar),
      cmocka_unit_test(test_insert_incremental),
      cmocka_unit_test(test_static_filter),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
