/* pred: exact geometric predicates for the mesher (orient3d, insphere), written for this project
 * after Shewchuk's "Adaptive precision floating-point arithmetic and fast robust geometric
 * predicates" (1997): a floating-point evaluation with a static error bound (his stage A bound),
 * and, when that cannot certify the sign, an exact evaluation in expansion arithmetic
 * (two-sum / two-product, zero-eliminating expansion sums and scalings). Plus a consistent symbolic
 * perturbation (simulation of simplicity on the paraboloid lifting, as CGAL does) for cospherical
 * points, so that the Delaunay kernel never sees a degenerate insphere.
 *
 * Sign convention of the project: positive for a positively oriented tetrahedron,
 * orient3d(a,b,c,d) has the sign of ((b-a) x (c-a)) . (d-a). The returned value is a real number
 * whose sign is exact; its magnitude is only an approximation of the determinant.
 * Requires IEEE double with round-to-nearest and no contraction (-ffp-contract=off, no fast-math).
 */
#ifndef PRED_H
#define PRED_H

#include <math.h>
#ifdef __SSE2__
#include <emmintrin.h>
#endif

/* sign of ((b-a)x(c-a)).(d-a), exact; 0 iff the four points are coplanar */
double pred_orient3d(const double a[3], const double b[3], const double c[3], const double d[3]);
/* > 0 when e is inside the circumsphere of positively oriented abcd, < 0 outside, 0 on it; exact */
double pred_insphere(const double a[3], const double b[3], const double c[3], const double d[3],
                     const double e[3]);
/* insphere with symbolic perturbation: never 0 for five distinct points with abcd positively
 * oriented. ia..ie are the points' distinct integer identities (vertex numbers): the perturbation
 * lifts point i by eps^(f(i)) with larger identities perturbed more, so every call over the same
 * point set agrees (the triangulation is the Delaunay triangulation of one perturbed set). */
int pred_insphere_sos(const double a[3], const double b[3], const double c[3], const double d[3],
                      const double e[3], int ia, int ib, int ic, int id, int ie);
/* Internal, inlined into dt3.c's loops (the call costs as much as the filter): the semi-static
 * first stage of pred_orient3d and pred_insphere (same sign conventions), 0.0 when it cannot
 * certify the sign (the caller then calls the full predicate). Shewchuk's stage-A test certifies
 * the sign when |det| exceeds errboundA times the permanent (the determinant's expression over
 * absolute values). The permanent is bounded by products of the largest absolute coordinate
 * differences mx, my, mz: each of orient3d's 6 permanent terms by mx*my*mz, each of insphere's 24
 * by mx*my*mz*(mx^2+my^2+mz^2), up to (1+eps)^12 of rounding, which the factors 6 and 24 times
 * (1 + 2^-30) cover with room for the rounding of the bound itself. So this costs 12 (or 9)
 * absolute values and maxima instead of the permanent's 40-odd operations, and only the rare
 * undecided case forms the permanent. The determinants are evaluated exactly as Shewchuk's
 * stage A does (same products, same association), which his bound assumes.
 * The _filt forms take a static bound sb first: pred__*_bound of the extents of a box that holds
 * every point of the call (dt3_build's input box). The rounded differences are at most the
 * rounded extents (rounding is monotone) and the bound's expression only grows with its
 * arguments, so sb is at least the semi-static bound and a determinant above it is certain; the
 * maxima are then formed only below it (sb = INFINITY: the semi-static filter alone). */
#define PRED__O3D_A ((7.0 + 56.0 * 0x1p-53) * 0x1p-53)
#define PRED__ISP_A ((16.0 + 224.0 * 0x1p-53) * 0x1p-53)
static inline double pred__max3(double a, double b, double c)
{
  double m = a > b ? a : b;
  return m > c ? m : c;
}
static inline double pred__orient3d_bound(double mx, double my, double mz)
{
  return PRED__O3D_A * (6.0 * (1.0 + 0x1p-30)) * (mx * my * mz);
}
static inline double pred__insphere_bound(double mx, double my, double mz)
{
  return PRED__ISP_A * (24.0 * (1.0 + 0x1p-30)) * (mx * my * mz) * (mx * mx + my * my + mz * mz);
}
static inline __attribute__((always_inline)) double pred__orient3d_filt(const double a[3], const double b[3], const double c[3],
                                         const double d[3], double sb)
{
  double bx = b[0] - a[0], by = b[1] - a[1], bz = b[2] - a[2];
  double cx = c[0] - a[0], cy = c[1] - a[1], cz = c[2] - a[2];
  double dx = d[0] - a[0], dy = d[1] - a[1], dz = d[2] - a[2];
  double det = bx * (cy * dz - cz * dy) + by * (cz * dx - cx * dz) + bz * (cx * dy - cy * dx);
  if (det > sb || -det > sb) return det;
  double mx = pred__max3(fabs(bx), fabs(cx), fabs(dx)),
         my = pred__max3(fabs(by), fabs(cy), fabs(dy)),
         mz = pred__max3(fabs(bz), fabs(cz), fabs(dz));
  double semi = pred__orient3d_bound(mx, my, mz);
  return det > semi || -det > semi ? det : 0.0;
}
static inline double pred__orient3d_semi(const double a[3], const double b[3], const double c[3],
                                         const double d[3])
{
  return pred__orient3d_filt(a, b, c, d, INFINITY);
}
typedef double pred__v2 __attribute__((vector_size(16)));
typedef long long pred__v2i __attribute__((vector_size(16)));
static inline pred__v2 pred__vabs(pred__v2 x)
{
  return (pred__v2)((pred__v2i)x & (pred__v2i){0x7fffffffffffffffll, 0x7fffffffffffffffll});
}
static inline pred__v2 pred__vmax(pred__v2 x, pred__v2 y)
{
#ifdef __SSE2__
  return _mm_max_pd(x, y);
#else
  pred__v2i m = x > y;
  return (pred__v2)(((pred__v2i)x & m) | ((pred__v2i)y & ~m));
#endif
}
#define PRED__SW(x) __builtin_shuffle((x), (pred__v2i){1, 0})
/* two lanes of SSE2 (GCC vector extensions): points a,c in one vector and b,d in the other; each
 * lane computes exactly the scalar expressions of Shewchuk's stage A (same products, same sums in
 * the same order; negations are exact), so its bound holds unchanged */
static inline __attribute__((always_inline)) double pred__insphere_filt(const double a[3], const double b[3], const double c[3],
                                         const double d[3], const double e[3], double sb)
{
  const pred__v2 ex = {e[0], e[0]}, ey = {e[1], e[1]}, ez = {e[2], e[2]}, ng = {-1.0, 1.0};
  pred__v2 xac = (pred__v2){a[0], c[0]} - ex, xbd = (pred__v2){b[0], d[0]} - ex;
  pred__v2 yac = (pred__v2){a[1], c[1]} - ey, ybd = (pred__v2){b[1], d[1]} - ey;
  pred__v2 zac = (pred__v2){a[2], c[2]} - ez, zbd = (pred__v2){b[2], d[2]} - ez;
  /* 2x2 minors in x,y: (ab, cd), (bc, da), (ac, bd) */
  pred__v2 m_abcd = xac * ybd - xbd * yac;
  pred__v2 m_bcda = xbd * PRED__SW(yac) - PRED__SW(xac) * ybd;
  pred__v2 xab = __builtin_shuffle(xac, xbd, (pred__v2i){0, 2}),
           xcd = __builtin_shuffle(xac, xbd, (pred__v2i){1, 3});
  pred__v2 yab = __builtin_shuffle(yac, ybd, (pred__v2i){0, 2}),
           ycd = __builtin_shuffle(yac, ybd, (pred__v2i){1, 3});
  pred__v2 m_acbd = xab * ycd - xcd * yab;
  pred__v2 acac = __builtin_shuffle(m_acbd, (pred__v2i){0, 0}),
           bdbd = __builtin_shuffle(m_acbd, (pred__v2i){1, 1});
  /* abc = (aez bc - bez ac) + cez ab,  cda = (cez da + dez ac) + aez cd */
  pred__v2 abc_cda = (zac * m_bcda + (zbd * ng) * acac) + PRED__SW(zac) * m_abcd;
  /* bcd = (bez cd - cez bd) + dez bc,  dab = (dez ab + aez bd) + bez da */
  pred__v2 bcd_dab =
      (zbd * PRED__SW(m_abcd) + (PRED__SW(zac) * ng) * bdbd) + PRED__SW(zbd) * m_bcda;
  pred__v2 l_ac = (xac * xac + yac * yac) + zac * zac, l_bd = (xbd * xbd + ybd * ybd) + zbd * zbd;
  /* det = (dlift abc - clift dab) + (blift cda - alift bcd) */
  pred__v2 u = PRED__SW(l_bd) * abc_cda - PRED__SW(l_ac) * PRED__SW(bcd_dab);
  double det = u[0] + u[1];
  if (det > sb || -det > sb) return -det;
  pred__v2 vx = pred__vabs(xac), wx = pred__vabs(xbd), vy = pred__vabs(yac), wy = pred__vabs(ybd);
  pred__v2 vz = pred__vabs(zac), wz = pred__vabs(zbd);
  pred__v2 mx2 = pred__vmax(vx, wx), my2 = pred__vmax(vy, wy), mz2 = pred__vmax(vz, wz);
  double mx = mx2[0] > mx2[1] ? mx2[0] : mx2[1], my = my2[0] > my2[1] ? my2[0] : my2[1];
  double mz = mz2[0] > mz2[1] ? mz2[0] : mz2[1];
  double semi = pred__insphere_bound(mx, my, mz);
  /* Shewchuk's layout is positive inside for his orientation, the opposite of ours */
  return det > semi || -det > semi ? -det : 0.0;
}
#undef PRED__SW
static inline double pred__insphere_semi(const double a[3], const double b[3], const double c[3],
                                         const double d[3], const double e[3])
{
  return pred__insphere_filt(a, b, c, d, e, INFINITY);
}

/* the exact-path counters, for benchmarks (not thread-safe; informational) */
struct pred_stats {
  unsigned long orient_exact, insphere_exact, insphere_sos;
};
extern struct pred_stats pred_stats;

#endif
