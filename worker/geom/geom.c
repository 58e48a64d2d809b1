/* geom: tetrahedron measures (see geom.h). Dihedral angle at an edge = pi minus the angle between
 * the outward normals of the two faces that share it. The circumcentre solves
 * 2 [b-a; c-a; d-a] x = [|b-a|^2; |c-a|^2; |d-a|^2] by Cramer's rule, relative to a. */
#include "geom.h"

#include <math.h>

static void sub(const double *p, const double *q, double *r)
{
  r[0] = p[0] - q[0];
  r[1] = p[1] - q[1];
  r[2] = p[2] - q[2];
}
static void cross(const double *u, const double *v, double *w)
{
  w[0] = u[1] * v[2] - u[2] * v[1];
  w[1] = u[2] * v[0] - u[0] * v[2];
  w[2] = u[0] * v[1] - u[1] * v[0];
}
static double dot(const double *u, const double *v) { return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]; }

double geom_tet_volume(const double *a, const double *b, const double *c, const double *d)
{
  double u[3], v[3], w[3], n[3];
  sub(b, a, u);
  sub(c, a, v);
  sub(d, a, w);
  cross(u, v, n);
  return dot(n, w) / 6.0;
}

void geom_tet_dihedrals(const double *a, const double *b, const double *c, const double *d,
                        double deg[6])
{
  const double *p[4] = {a, b, c, d};
  /* outward normal of the face opposite vertex i; faces (1,2,3),(0,3,2),(0,1,3),(0,2,1) are
   * outward for a positive tet, and the sign flips consistently for a negative one */
  static const int f[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
  double n[4][3];
  for (int i = 0; i < 4; i++) {
    double u[3], v[3];
    sub(p[f[i][1]], p[f[i][0]], u);
    sub(p[f[i][2]], p[f[i][0]], v);
    cross(u, v, n[i]);
    double l = sqrt(dot(n[i], n[i]));
    if (l > 0) {
      n[i][0] /= l;
      n[i][1] /= l;
      n[i][2] /= l;
    }
  }
  /* edge (i,j) is shared by the faces opposite the other two vertices k,l */
  static const int e[6][4] = {{0, 1, 2, 3}, {0, 2, 1, 3}, {0, 3, 1, 2},
                              {1, 2, 0, 3}, {1, 3, 0, 2}, {2, 3, 0, 1}};
  for (int k = 0; k < 6; k++) {
    double cs = -dot(n[e[k][2]], n[e[k][3]]);
    if (cs > 1) cs = 1;
    if (cs < -1) cs = -1;
    deg[k] = acos(cs) * (180.0 / M_PI);
  }
  if (geom_tet_volume(a, b, c, d) == 0.0)
    for (int k = 0; k < 6; k++) deg[k] = deg[k] > 90 ? 180 : 0;
}

double geom_tet_min_dihedral(const double *a, const double *b, const double *c, const double *d,
                             double *max_out)
{
  double deg[6], mn = 180, mx = 0;
  geom_tet_dihedrals(a, b, c, d, deg);
  for (int k = 0; k < 6; k++) {
    if (deg[k] < mn) mn = deg[k];
    if (deg[k] > mx) mx = deg[k];
  }
  if (max_out) *max_out = mx;
  return mn;
}

int geom_tet_circumcentre(const double *a, const double *b, const double *c, const double *d,
                          double centre[3])
{
  double u[3], v[3], w[3], vw[3], wu[3], uv[3];
  sub(b, a, u);
  sub(c, a, v);
  sub(d, a, w);
  cross(v, w, vw);
  cross(w, u, wu);
  cross(u, v, uv);
  double den = 2.0 * dot(u, vw);
  if (den == 0.0 || !isfinite(den)) return -1;
  double lu = dot(u, u), lv = dot(v, v), lw = dot(w, w);
  for (int k = 0; k < 3; k++) centre[k] = a[k] + (lu * vw[k] + lv * wu[k] + lw * uv[k]) / den;
  return 0;
}

double geom_tet_radius_edge(const double *a, const double *b, const double *c, const double *d)
{
  double cc[3], r[3];
  if (geom_tet_circumcentre(a, b, c, d, cc)) return HUGE_VAL;
  sub(cc, a, r);
  double R2 = dot(r, r);
  const double *p[4] = {a, b, c, d};
  double m = HUGE_VAL;
  for (int i = 0; i < 4; i++)
    for (int j = i + 1; j < 4; j++) {
      double e[3];
      sub(p[j], p[i], e);
      double l = dot(e, e);
      if (l < m) m = l;
    }
  return m > 0 ? sqrt(R2 / m) : HUGE_VAL;
}

int geom_tri_circumcentre(const double *a, const double *b, const double *c, double centre[3])
{
  double u[3], v[3], n[3], t1[3], t2[3];
  sub(b, a, u);
  sub(c, a, v);
  cross(u, v, n);
  double den = 2.0 * dot(n, n);
  if (den == 0.0 || !isfinite(den)) return -1;
  /* centre = a + (|u|^2 (v x n) + |v|^2 (n x u)) / (2 |n|^2) */
  cross(v, n, t1);
  cross(n, u, t2);
  double lu = dot(u, u), lv = dot(v, v);
  for (int k = 0; k < 3; k++) centre[k] = a[k] + (lu * t1[k] + lv * t2[k]) / den;
  return 0;
}

/* Squared distance from p to triangle abc, and the closest point q (Ericson, Real-Time Collision
 * Detection, 5.1.5): the Voronoi regions of the vertices, then of the edges, else the face. */
double geom_tri_closest(const double *p, const double *a, const double *b, const double *c, double q[3])
{
  double ab[3], ac[3], ap[3];
  for (int k = 0; k < 3; k++) {
    ab[k] = b[k] - a[k];
    ac[k] = c[k] - a[k];
    ap[k] = p[k] - a[k];
  }
  double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) {
    for (int k = 0; k < 3; k++) q[k] = a[k];
    goto out;
  }
  double bp[3];
  for (int k = 0; k < 3; k++) bp[k] = p[k] - b[k];
  double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) {
    for (int k = 0; k < 3; k++) q[k] = b[k];
    goto out;
  }
  double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    double v = d1 / (d1 - d3);
    for (int k = 0; k < 3; k++) q[k] = a[k] + v * ab[k];
    goto out;
  }
  double cp[3];
  for (int k = 0; k < 3; k++) cp[k] = p[k] - c[k];
  double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) {
    for (int k = 0; k < 3; k++) q[k] = c[k];
    goto out;
  }
  double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    double w = d2 / (d2 - d6);
    for (int k = 0; k < 3; k++) q[k] = a[k] + w * ac[k];
    goto out;
  }
  double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    for (int k = 0; k < 3; k++) q[k] = b[k] + w * (c[k] - b[k]);
    goto out;
  }
  {
    double den = 1.0 / (va + vb + vc), v = vb * den, w = vc * den;
    for (int k = 0; k < 3; k++) q[k] = a[k] + ab[k] * v + ac[k] * w;
  }
out:;
  double d[3] = {p[0] - q[0], p[1] - q[1], p[2] - q[2]};
  return dot(d, d);
}
