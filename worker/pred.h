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
 * Requires IEEE double with round-to-nearest and no contraction (-ffp-contract=off, no fast-math). */
#ifndef PRED_H
#define PRED_H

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
/* the exact-path counters, for benchmarks (not thread-safe; informational) */
struct pred_stats { unsigned long orient_exact, insphere_exact, insphere_sos; };
extern struct pred_stats pred_stats;

#endif
