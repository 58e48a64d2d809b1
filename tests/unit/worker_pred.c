/* Unit tests for worker/geom/pred.c and geom.c: the exact predicates against an exact integer
 * reference (__int128 determinants on integer coordinates, which doubles hold exactly), on random
 * inputs and on near-degenerate ones where the floating-point filter cannot decide (four points on
 * a plane with coordinates near 2^39, five on a sphere x^2+y^2+z^2 = R^2 with integer points, each
 * then moved by one unit); the semi-static first stages against the same reference where they
 * decide; the symbolic perturbation; and the tetrahedron measures. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>

#include "geom.h"
#include "pred.h"

typedef __int128 i128;

static int sgn_d(double x)
{
  return (x > 0) - (x < 0);
}
static int sgn_i(i128 x)
{
  return (x > 0) - (x < 0);
}

static i128 ref_orient(const double *a, const double *b, const double *c, const double *d)
{
  i128 u[3], v[3], w[3];
  for (int k = 0; k < 3; k++) {
    u[k] = (i128)b[k] - (i128)a[k];
    v[k] = (i128)c[k] - (i128)a[k];
    w[k] = (i128)d[k] - (i128)a[k];
  }
  return u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) +
         u[2] * (v[0] * w[1] - v[1] * w[0]);
}

/* positive when e is inside the sphere of positively oriented abcd: -det[A |A|^2; ...], A = a-e */
static i128 ref_insphere(const double *a, const double *b, const double *c, const double *d,
                         const double *e)
{
  const double *p[4] = {a, b, c, d};
  i128 m[4][4];
  for (int i = 0; i < 4; i++) {
    m[i][3] = 0;
    for (int k = 0; k < 3; k++) {
      m[i][k] = (i128)p[i][k] - (i128)e[k];
      m[i][3] += m[i][k] * m[i][k];
    }
  }
  /* Laplace expansion along the lift column */
  i128 det = 0;
  for (int i = 0; i < 4; i++) {
    i128 r[3][3];
    for (int rr = 0, j = 0; j < 4; j++) {
      if (j == i) continue;
      for (int k = 0; k < 3; k++)
        r[rr][k] = m[j][k];
      rr++;
    }
    i128 minor = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1]) -
                 r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0]) +
                 r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
    i128 cof = m[i][3] * minor;
    det += ((i + 3) % 2 == 0) ? cof : -cof; /* (-1)^(i+3) for column 3 (0-based) */
  }
  return -det;
}

static uint64_t rng = 88172645463325252ull;
static int64_t rnd(int64_t lo, int64_t hi)
{
  rng ^= rng << 13;
  rng ^= rng >> 7;
  rng ^= rng << 17;
  return lo + (int64_t)(rng % (uint64_t)(hi - lo + 1));
}

static void test_orient_sign_convention(void **state)
{
  (void)state;
  double a[3] = {0, 0, 0}, b[3] = {1, 0, 0}, c[3] = {0, 1, 0}, d[3] = {0, 0, 1};
  assert_true(pred_orient3d(a, b, c, d) > 0);
  assert_true(pred_orient3d(b, a, c, d) < 0);
  double e[3] = {0.25, 0.25, 0.25}, f[3] = {2, 2, 2};
  assert_true(pred_insphere(a, b, c, d, e) > 0);
  assert_true(pred_insphere(a, b, c, d, f) < 0);
  assert_true(geom_tet_volume(a, b, c, d) > 0);
}

static void test_orient_random_and_near_planar(void **state)
{
  (void)state;
  int agree = 0, zeros = 0, exact_before = (int)pred_stats.orient_exact;
  for (int it = 0; it < 20000; it++) {
    double p[4][3];
    const int64_t R = (int64_t)1 << 39;
    for (int i = 0; i < 3; i++)
      for (int k = 0; k < 3; k++)
        p[i][k] = (double)rnd(-R, R);
    if (it % 2) {
      /* d = a + s(b-a) + t(c-a) with small integers s, t: exactly on the plane of abc, then
       * (two times in three) one unit off it */
      int64_t s = rnd(-3, 3), t = rnd(-3, 3);
      for (int k = 0; k < 3; k++) {
        p[3][k] = p[0][k] + (double)s * (p[1][k] - p[0][k]) + (double)t * (p[2][k] - p[0][k]);
      }
      /* coordinates may exceed 2^42 but stay integers below 2^53 */
      p[3][rnd(0, 2)] += (double)rnd(-1, 1);
    } else {
      for (int k = 0; k < 3; k++)
        p[3][k] = (double)rnd(-R, R);
    }
    int s1 = sgn_d(pred_orient3d(p[0], p[1], p[2], p[3]));
    int s2 = sgn_i(ref_orient(p[0], p[1], p[2], p[3]));
    agree += s1 == s2;
    zeros += s2 == 0;
  }
  assert_int_equal(agree, 20000);
  assert_true(zeros > 1000); /* exact zeros were exercised */
  assert_true((int)pred_stats.orient_exact - exact_before >= zeros); /* and the exact path */
}

/* Four points in one plane x_k = c with coordinates no grid holds (0.1 steps, c = 0.3): exactly
 * zero, answered before the expansion (its counter does not move); one ulp off the plane, the
 * sign of a well-conditioned lift of the same side. */
static void test_orient_axis_planes(void **state)
{
  (void)state;
  for (int k = 0; k < 3; k++) {
    unsigned long exact0 = pred_stats.orient_exact;
    int zeros = 0, signs = 0;
    for (int it = 0; it < 2000; it++) {
      double p[4][3];
      for (int i = 0; i < 4; i++)
        for (int j = 0; j < 3; j++)
          p[i][j] = j == k ? 0.3 : 0.1 * (double)rnd(-50, 50) + 1e-3 * (double)rnd(0, 9);
      double o = pred_orient3d(p[0], p[1], p[2], p[3]);
      zeros += o == 0;
      double up[3] = {p[3][0], p[3][1], p[3][2]}, far[3] = {p[3][0], p[3][1], p[3][2]};
      up[k] = nextafter(0.3, 1.0);
      far[k] = 1.3;
      int want = sgn_d(pred_orient3d(p[0], p[1], p[2], far));
      signs += sgn_d(pred_orient3d(p[0], p[1], p[2], up)) == want;
    }
    assert_int_equal(zeros, 2000);
    assert_int_equal(signs, 2000);
    /* the lifted ones may take the expansion, the zeros not */
    assert_true(pred_stats.orient_exact - exact0 < 2000);
  }
}

/* integer points on the sphere of radius R = m^2+n^2+p^2+q^2 (Euler's four-square parametrisation
 * of Pythagorean quadruples), scaled by k and shifted: all exactly cospherical */
static int sphere_points(int64_t R, int64_t k, double (*out)[3], int max)
{
  int n = 0;
  for (int64_t m = -40; m <= 40; m++)
    for (int64_t a = -40; a <= 40; a++)
      for (int64_t b = -40; b <= 40; b++) {
        int64_t q2 = R - m * m - a * a - b * b;
        if (q2 < 0) continue;
        int64_t q = (int64_t)llround(sqrt((double)q2));
        if (q * q != q2 || n >= max) continue;
        out[n][0] = (double)(k * (m * m + a * a - b * b - q * q) + 123457);
        out[n][1] = (double)(k * 2 * (m * q + a * b) - 98765);
        out[n][2] = (double)(k * 2 * (a * q - m * b) + 31);
        n++;
      }
  return n;
}

static void test_insphere_cospherical(void **state)
{
  (void)state;
  static double s[4000][3];
  int n = sphere_points(1105, 397, s, 4000); /* radius 438685, centre off the origin */
  assert_true(n > 500);
  int agree = 0, zeros = 0, tested = 0;
  for (int it = 0; it < 4000; it++) {
    const double *p[5];
    double moved[3];
    for (int i = 0; i < 5; i++)
      p[i] = s[rnd(0, n - 1)];
    if (ref_orient(p[0], p[1], p[2], p[3]) == 0) continue;
    if (ref_orient(p[0], p[1], p[2], p[3]) < 0) {
      const double *t = p[0];
      p[0] = p[1];
      p[1] = t;
    }
    if (it % 3 == 1) { /* one unit off the sphere */
      for (int k = 0; k < 3; k++)
        moved[k] = p[4][k];
      moved[rnd(0, 2)] += (double)rnd(-1, 1);
      p[4] = moved;
    }
    int s1 = sgn_d(pred_insphere(p[0], p[1], p[2], p[3], p[4]));
    int s2 = sgn_i(ref_insphere(p[0], p[1], p[2], p[3], p[4]));
    tested++;
    agree += s1 == s2;
    zeros += s2 == 0;
  }
  assert_int_equal(agree, tested);
  assert_true(zeros > tested / 3);
}

static void test_insphere_random(void **state)
{
  (void)state;
  int agree = 0, tested = 0;
  for (int it = 0; it < 20000; it++) {
    double p[5][3];
    for (int i = 0; i < 5; i++)
      for (int k = 0; k < 3; k++)
        p[i][k] = (double)rnd(-(1 << 20), 1 << 20);
    if (it % 2) /* e near the centre of mass: a mix of clear and close calls */
      for (int k = 0; k < 3; k++)
        p[4][k] = (double)rnd(-8, 8);
    i128 o = ref_orient(p[0], p[1], p[2], p[3]);
    if (o == 0) continue;
    if (o < 0)
      for (int k = 0; k < 3; k++) {
        double t = p[0][k];
        p[0][k] = p[1][k];
        p[1][k] = t;
      }
    tested++;
    agree += sgn_d(pred_insphere(p[0], p[1], p[2], p[3], p[4])) ==
             sgn_i(ref_insphere(p[0], p[1], p[2], p[3], p[4]));
  }
  assert_int_equal(agree, tested);
}

/* The semi-static first stages (pred__orient3d_semi, pred__insphere_semi: the bound from the
 * largest coordinate differences, inlined into the Delaunay kernel): whenever they decide, the
 * sign is the exact one. Inputs straddle the bound: a point moved off a plane (or a sphere) by
 * 2^k units for k = 0..40, so that for some k the determinant is just above or below the bound;
 * both outcomes (decided, undecided) must occur. */
static void test_semi_static_stage(void **state)
{
  (void)state;
  int decided = 0, undecided = 0;
  const int64_t R = (int64_t)1 << 39;
  for (int it = 0; it < 3000; it++) {
    double p[4][3];
    /* a thin triangle abc (c within 2^20 of the midpoint of ab), d on its plane, then moved */
    for (int i = 0; i < 2; i++)
      for (int k = 0; k < 3; k++)
        p[i][k] = (double)rnd(-R, R);
    for (int k = 0; k < 3; k++)
      p[2][k] = p[0][k] + floor((p[1][k] - p[0][k]) / 2) + (double)rnd(-(1 << 20), 1 << 20);
    int64_t s = rnd(-3, 3), t = rnd(-3, 3);
    for (int k = 0; k < 3; k++)
      p[3][k] = p[0][k] + (double)s * (p[1][k] - p[0][k]) + (double)t * (p[2][k] - p[0][k]);
    p[3][rnd(0, 2)] += (double)(rnd(0, 1) ? 1 : -1) * ldexp(1.0, (int)(it % 41));
    double o = pred__orient3d_semi(p[0], p[1], p[2], p[3]);
    if (o == 0.0)
      undecided++;
    else {
      decided++;
      assert_int_equal(sgn_d(o), sgn_i(ref_orient(p[0], p[1], p[2], p[3])));
    }
    assert_int_equal(sgn_d(pred_orient3d(p[0], p[1], p[2], p[3])),
                     sgn_i(ref_orient(p[0], p[1], p[2], p[3])));
  }
  print_message("orient3d semi-static: %d decided, %d not\n", decided, undecided);
  assert_true(decided > 300 && undecided > 300);
  /* insphere: a tet of size 2^k (k = 0..21) around a random centre, e anywhere in the 2^22 box
   * (differences up to 2^23, so the integer reference stays below 2^127): small tets far from e
   * are where the bound from the largest differences cannot decide */
  int idec = 0, iund = 0;
  for (int it = 0; it < 4000; it++) {
    double q[5][3];
    int64_t h = (int64_t)1 << (it % 22);
    for (int k = 0; k < 3; k++) {
      int64_t c = rnd(-(1 << 21), 1 << 21);
      for (int i = 0; i < 4; i++)
        q[i][k] = (double)(c + rnd(-h, h));
      q[4][k] = (double)rnd(-(1 << 21), 1 << 21);
    }
    i128 o = ref_orient(q[0], q[1], q[2], q[3]);
    if (o == 0) continue;
    if (o < 0)
      for (int k = 0; k < 3; k++) {
        double t = q[0][k];
        q[0][k] = q[1][k];
        q[1][k] = t;
      }
    double v = pred__insphere_semi(q[0], q[1], q[2], q[3], q[4]);
    int ref = sgn_i(ref_insphere(q[0], q[1], q[2], q[3], q[4]));
    if (v == 0.0)
      iund++;
    else {
      idec++;
      assert_int_equal(sgn_d(v), ref);
    }
    assert_int_equal(sgn_d(pred_insphere(q[0], q[1], q[2], q[3], q[4])), ref);
  }
  print_message("insphere semi-static: %d decided, %d not\n", idec, iund);
  assert_true(idec > 200 && iund > 200);
}

/* SoS: never zero on distinct points; for the 8 corners of a cube (all cospherical), of the two
 * ways to split a face the perturbation must choose consistently: exactly one of the two
 * tetrahedra sharing a square face sees the opposite corner outside */
static void test_insphere_sos(void **state)
{
  (void)state;
  double c[8][3];
  for (int i = 0; i < 8; i++) {
    c[i][0] = i & 1;
    c[i][1] = (i >> 1) & 1;
    c[i][2] = (i >> 2) & 1;
  }
  int nonzero = 0, calls = 0;
  for (int a = 0; a < 8; a++)
    for (int b = 0; b < 8; b++)
      for (int cc = 0; cc < 8; cc++)
        for (int d = 0; d < 8; d++) {
          if (a == b || a == cc || a == d || b == cc || b == d || cc == d) continue;
          double o = pred_orient3d(c[a], c[b], c[cc], c[d]);
          if (o <= 0) continue;
          for (int e = 0; e < 8; e++) {
            if (e == a || e == b || e == cc || e == d) continue;
            int s = pred_insphere_sos(c[a], c[b], c[cc], c[d], c[e], a, b, cc, d, e);
            calls++;
            nonzero += s != 0;
            /* invariant under even permutations of abcd */
            int s2 = pred_insphere_sos(c[b], c[a], c[d], c[cc], c[e], b, a, d, cc, e);
            assert_int_equal(s, s2);
            assert_true(pred_insphere(c[a], c[b], c[cc], c[d], c[e]) == 0.0);
          }
        }
  assert_true(calls > 0);
  assert_int_equal(nonzero, calls);
}

static void test_geom(void **state)
{
  (void)state;
  double a[3] = {1, 1, 1}, b[3] = {1, -1, -1}, c[3] = {-1, 1, -1}, d[3] = {-1, -1, 1};
  if (geom_tet_volume(a, b, c, d) < 0) {
    double t[3] = {a[0], a[1], a[2]};
    for (int k = 0; k < 3; k++) {
      a[k] = b[k];
      b[k] = t[k];
    }
  }
  double deg[6];
  geom_tet_dihedrals(a, b, c, d, deg);
  for (int k = 0; k < 6; k++)
    assert_true(fabs(deg[k] - 70.528779) < 1e-5);
  assert_true(fabs(geom_tet_radius_edge(a, b, c, d) - sqrt(6.0) / 4) < 1e-12);
  double cc[3];
  assert_int_equal(geom_tet_circumcentre(a, b, c, d, cc), 0);
  for (int k = 0; k < 3; k++)
    assert_true(fabs(cc[k]) < 1e-12);
  assert_true(fabs(geom_tet_volume(a, b, c, d) - 8.0 / 3.0) < 1e-12);
  /* the corner tet of a cube: dihedrals 90 (three), 60 (three: edges from the right-angle
   * corner), and at the edges of the hypotenuse face acos(1/sqrt3)=54.7 */
  double o[3] = {0, 0, 0}, x[3] = {1, 0, 0}, y[3] = {0, 1, 0}, z[3] = {0, 0, 1};
  geom_tet_dihedrals(o, x, y, z, deg);
  int n90 = 0, n547 = 0;
  for (int k = 0; k < 6; k++) {
    n90 += fabs(deg[k] - 90) < 1e-9;
    n547 += fabs(deg[k] - 54.7356103) < 1e-6;
  }
  assert_int_equal(n90, 3);
  assert_int_equal(n547, 3);
  double tc[3];
  assert_int_equal(geom_tri_circumcentre(x, y, z, tc), 0);
  for (int k = 0; k < 3; k++)
    assert_true(fabs(tc[k] - 1.0 / 3) < 1e-12);
}

/* Differences that round to integers while the true ones are not (the doubles 1.1 - 0.1 differ
 * by 1 + 8.3e-17): the determinant of the rounded differences is 0, the true one is not. The
 * expected signs and values come from exact rational arithmetic (Python's fractions) on the same
 * doubles. A fast path that trusted the rounded integers answered 0 for both. */
static void test_rounded_integer_differences(void **state)
{
  (void)state;
  const double a[3] = {0, 0, 0.1}, b[3] = {1, 0, 1.1}, c[3] = {0, 1, 0.1}, d[3] = {2, 0, 2.1};
  double o = pred_orient3d(a, b, c, d); /* exact: -8.326672684688674e-17 */
  assert_true(o < 0);
  assert_true(fabs(o + 8.326672684688674e-17) < 1e-30);
  assert_true(pred_orient3d(b, a, c, d) > 0);
  /* integer-rounded differences on a cospherical lattice configuration; truly e is inside */
  const double p[3] = {3.7, 3.1, 1.1}, q[3] = {0.7, 3.1, 0.1}, r[3] = {1.7, 2.1, 0.1},
               s[3] = {3.7, 2.1, 2.1}, e[3] = {1.7, 1.1, 1.1};
  assert_true(pred_orient3d(p, q, r, s) > 0);
  double i = pred_insphere(p, q, r, s, e); /* exact: +1.332267629550188e-15 */
  assert_true(i > 0);
  assert_true(fabs(i - 1.332267629550188e-15) < 1e-28);
  assert_true(pred_insphere(q, p, r, s, e) < 0);
  /* and the dyadic grid (multiples of 0.5, as marching-tetrahedra surfaces) stays exact: a
   * coplanar set is 0, a tet off the plane by half a unit has the integer determinant's sign */
  const double g0[3] = {0.5, 0.5, 1.5}, g1[3] = {2.5, 0.5, 1.5}, g2[3] = {0.5, 3.5, 1.5},
               g3[3] = {7.5, 9.5, 1.5}, g4[3] = {7.5, 9.5, 2.0};
  assert_true(pred_orient3d(g0, g1, g2, g3) == 0.0);
  assert_true(pred_orient3d(g0, g1, g2, g4) > 0);
}

/* closest point on a triangle: one point in each of the seven Voronoi regions, then random
 * points against a dense sampling of the triangle (nothing sampled may be closer) */
static void test_tri_closest(void **state)
{
  (void)state;
  const double a[3] = {0, 0, 0}, b[3] = {1, 0, 0}, c[3] = {0, 1, 0};
  const struct {
    double p[3], q[3], d2;
  } k[] = {
      {{-1, -1, 2}, {0, 0, 0}, 6},        {{2, -1, 0}, {1, 0, 0}, 2},
      {{-1, 2, 0}, {0, 1, 0}, 2},         {{0.5, -1, 3}, {0.5, 0, 0}, 10},
      {{-2, 0.25, 0}, {0, 0.25, 0}, 4},   {{1, 1, 1}, {0.5, 0.5, 0}, 1.5},
      {{0.2, 0.3, -2}, {0.2, 0.3, 0}, 4},
  };
  for (size_t i = 0; i < sizeof k / sizeof k[0]; i++) {
    double q[3];
    assert_true(fabs(geom_tri_closest(k[i].p, a, b, c, q) - k[i].d2) < 1e-12);
    for (int j = 0; j < 3; j++)
      assert_true(fabs(q[j] - k[i].q[j]) < 1e-12);
  }
  const double e[3] = {0.3, -0.7, 1.9}, f[3] = {2.1, 0.4, -0.5}, g[3] = {-0.8, 1.6, 0.2};
  uint64_t r = 88172645463325252ull;
  for (int it = 0; it < 200; it++) {
    double p[3], q[3];
    for (int j = 0; j < 3; j++) {
      r ^= r << 13, r ^= r >> 7, r ^= r << 17;
      p[j] = (double)(r >> 11) / 9007199254740992.0 * 6 - 3;
    }
    double d2 = geom_tri_closest(p, e, f, g, q), best = HUGE_VAL;
    for (int u = 0; u <= 100; u++)
      for (int v = 0; u + v <= 100; v++) {
        double s = 0;
        for (int j = 0; j < 3; j++) {
          double x = e[j] + (f[j] - e[j]) * u / 100.0 + (g[j] - e[j]) * v / 100.0 - p[j];
          s += x * x;
        }
        if (s < best) best = s;
      }
    assert_true(d2 <= best + 1e-12);
    assert_true(best - d2 < 0.05); /* the sampling's spacing bounds how far off it can be */
    double s = 0;
    for (int j = 0; j < 3; j++) s += (q[j] - p[j]) * (q[j] - p[j]);
    assert_true(fabs(s - d2) < 1e-12);
  }
}

int main(void)
{
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_orient_sign_convention),
      cmocka_unit_test(test_orient_random_and_near_planar),
      cmocka_unit_test(test_orient_axis_planes),
      cmocka_unit_test(test_insphere_cospherical),
      cmocka_unit_test(test_insphere_random),
      cmocka_unit_test(test_semi_static_stage),
      cmocka_unit_test(test_insphere_sos),
      cmocka_unit_test(test_geom),
      cmocka_unit_test(test_tri_closest),
      cmocka_unit_test(test_rounded_integer_differences),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
