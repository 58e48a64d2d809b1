/* surf: surface checks, orientation, volume and area (see surf.h).
 *
 * DESIGN. Topology comes from one sort of the 3*nt directed edges by their undirected key: an
 * edge group of size one is open, of size over two non-manifold, of size two with equal
 * directions inconsistent. With every edge manifold, each triangle corner has a successor around
 * its vertex (across the corner's outgoing edge), and the cycles of that permutation are the
 * fans at each vertex: more than one cycle at a vertex is a pinch. Self-intersection: a uniform
 * grid over triangle bounding boxes; each pair of triangles whose boxes overlap is tested once,
 * in the cell holding the low corner of the boxes' intersection, by surf_tri_tri_v, which reduces
 * every case to exact segment-triangle tests (two triangles in general position meet iff an edge
 * of one meets the other; with a shared vertex, iff the edge opposite it in one meets the other;
 * with a shared edge, iff they are coplanar and fold onto the same side). Coplanar cases use the
 * 3-D predicate with an apex point off the plane, so orient3d remains the only predicate. */
#include "surf.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "geom.h"
#include "pred.h"
#include "tgrid.h"
#include "tp_err.h"

void surface_free(struct surface *s)
{
  if (!s) return;
  free(s->xyz);
  free(s->tri);
  s->xyz = NULL;
  s->tri = NULL;
  s->nv = s->nt = 0;
}

/* ---- volume, area ---- */

static void bbox_center(const struct surface *s, double c[3])
{
  double lo[3] = {DBL_MAX, DBL_MAX, DBL_MAX}, hi[3] = {-DBL_MAX, -DBL_MAX, -DBL_MAX};
  for (int i = 0; i < s->nv; i++)
    for (int k = 0; k < 3; k++) {
      double x = s->xyz[3 * i + k];
      if (x < lo[k]) lo[k] = x;
      if (x > hi[k]) hi[k] = x;
    }
  for (int k = 0; k < 3; k++) c[k] = s->nv ? 0.5 * (lo[k] + hi[k]) : 0;
}

static double tri_vol6(const double *a, const double *b, const double *c, const double *o)
{
  double p[3], q[3], r[3];
  for (int k = 0; k < 3; k++) {
    p[k] = a[k] - o[k];
    q[k] = b[k] - o[k];
    r[k] = c[k] - o[k];
  }
  return p[0] * (q[1] * r[2] - q[2] * r[1]) + p[1] * (q[2] * r[0] - q[0] * r[2]) +
         p[2] * (q[0] * r[1] - q[1] * r[0]);
}

double surf_volume(const struct surface *s)
{
  double o[3], v = 0;
  bbox_center(s, o);
  for (int t = 0; t < s->nt; t++) {
    const int *f = s->tri + 3 * t;
    v += tri_vol6(s->xyz + 3 * f[0], s->xyz + 3 * f[1], s->xyz + 3 * f[2], o);
  }
  return v / 6.0;
}

static double tri_area(const double *a, const double *b, const double *c)
{
  double u[3], w[3];
  for (int k = 0; k < 3; k++) {
    u[k] = b[k] - a[k];
    w[k] = c[k] - a[k];
  }
  double x = u[1] * w[2] - u[2] * w[1], y = u[2] * w[0] - u[0] * w[2], z = u[0] * w[1] - u[1] * w[0];
  return 0.5 * sqrt(x * x + y * y + z * z);
}

double surf_area(const struct surface *s)
{
  double a = 0;
  for (int t = 0; t < s->nt; t++) {
    const int *f = s->tri + 3 * t;
    a += tri_area(s->xyz + 3 * f[0], s->xyz + 3 * f[1], s->xyz + 3 * f[2]);
  }
  return a;
}

/* ---- exact intersection tests ---- */

static int orient(const double *a, const double *b, const double *c, const double *d)
{
  double o = pred_orient3d(a, b, c, d);
  return (o > 0) - (o < 0);
}

/* A point off the plane of (non-degenerate) triangle abc, or -1 if abc is degenerate. */
static int apex(const double *a, const double *b, const double *c, double e[3])
{
  double u[3], w[3], n[3];
  for (int k = 0; k < 3; k++) {
    u[k] = b[k] - a[k];
    w[k] = c[k] - a[k];
  }
  n[0] = u[1] * w[2] - u[2] * w[1];
  n[1] = u[2] * w[0] - u[0] * w[2];
  n[2] = u[0] * w[1] - u[1] * w[0];
  double nl = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  double L = fabs(u[0]) + fabs(u[1]) + fabs(u[2]) + fabs(a[0]) + fabs(a[1]) + fabs(a[2]) + 1.0;
  if (nl > 0) {
    for (int k = 0; k < 3; k++) e[k] = a[k] + n[k] / nl * L;
    if (orient(a, b, c, e)) return 0;
  }
  for (int ax = 0; ax < 3; ax++) {
    for (int k = 0; k < 3; k++) e[k] = a[k] + (k == ax ? L : 0.0);
    if (orient(a, b, c, e)) return 0;
  }
  return -1;
}

static int degenerate(const double *a, const double *b, const double *c)
{
  double e[3];
  return apex(a, b, c, e) != 0;
}

/* collinear r lies on closed segment pq: inside its bounding box */
static int on_seg(const double *p, const double *q, const double *r)
{
  for (int k = 0; k < 3; k++)
    if (r[k] < fmin(p[k], q[k]) || r[k] > fmax(p[k], q[k])) return 0;
  return 1;
}

/* closed segments pq and rs in one plane, from the four sides: d1, d2 of r, s against line pq,
 * d3, d4 of p, q against line rs (each orient(.., .., x, e) with e the plane's apex) */
static int seg_seg_2d(int d1, int d2, int d3, int d4, const double *p, const double *q,
                      const double *r, const double *s)
{
  if (d1 * d2 < 0 && d3 * d4 < 0) return 1;
  if (d1 == 0 && on_seg(p, q, r)) return 1;
  if (d2 == 0 && on_seg(p, q, s)) return 1;
  if (d3 == 0 && on_seg(r, s, p)) return 1;
  if (d4 == 0 && on_seg(r, s, q)) return 1;
  return 0;
}

/* closed segment pq and (non-degenerate) triangle abc in one plane whose apex is e: an end inside
 * the triangle, or the segment meeting one of its edges. Each side is computed once: 9 orients at
 * most, where testing each end and each edge on its own took 19 (voxel surfaces are full of
 * coplanar neighbours, and the remesher tests millions of them) */
static int seg_tri_2d(const double *p, const double *q, const double *a, const double *b,
                      const double *c, const double *e)
{
  int tau = orient(a, b, c, e);
  int pa = orient(a, b, p, e), pb = orient(b, c, p, e), pc = orient(c, a, p, e);
  if (pa * tau >= 0 && pb * tau >= 0 && pc * tau >= 0) return 1;
  int qa = orient(a, b, q, e), qb = orient(b, c, q, e), qc = orient(c, a, q, e);
  if (qa * tau >= 0 && qb * tau >= 0 && qc * tau >= 0) return 1;
  int la = orient(p, q, a, e), lb = orient(p, q, b, e), lc = orient(p, q, c, e);
  return seg_seg_2d(la, lb, pa, qa, p, q, a, b) || seg_seg_2d(lb, lc, pb, qb, p, q, b, c) ||
         seg_seg_2d(lc, la, pc, qc, p, q, c, a);
}

int surf_seg_tri(const double *p, const double *q, const double *a, const double *b,
                 const double *c)
{
  int sp = orient(a, b, c, p), sq = orient(a, b, c, q);
  if (sp * sq > 0) return 0;
  if (sp == 0 && sq == 0) {
    double e[3];
    if (apex(a, b, c, e)) return 1; /* degenerate triangle: treat as meeting (conservative) */
    return seg_tri_2d(p, q, a, b, c, e);
  }
  int s1 = orient(p, q, a, b), s2 = orient(p, q, b, c), s3 = orient(p, q, c, a);
  return !((s1 > 0 || s2 > 0 || s3 > 0) && (s1 < 0 || s2 < 0 || s3 < 0));
}

int surf_tri_tri_v(const double *xyz, const int *t, const int *u)
{
  int si = -1, sj = -1, ns = 0, ti[3], uj[3];
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      if (t[i] == u[j]) {
        ti[ns] = i;
        uj[ns] = j;
        ns++;
        si = i;
        sj = j;
      }
  const double *A[3], *B[3];
  for (int i = 0; i < 3; i++) {
    A[i] = xyz + 3 * (size_t)t[i];
    B[i] = xyz + 3 * (size_t)u[i];
  }
  if (ns >= 3) return 1;
  /* a degenerate triangle needs no test of its own: surf_seg_tri reports it as meeting */
  if (ns == 0) {
    for (int i = 0; i < 3; i++)
      if (surf_seg_tri(A[i], A[(i + 1) % 3], B[0], B[1], B[2]) ||
          surf_seg_tri(B[i], B[(i + 1) % 3], A[0], A[1], A[2]))
        return 1;
    return 0;
  }
  if (ns == 1)
    return surf_seg_tri(A[(si + 1) % 3], A[(si + 2) % 3], B[0], B[1], B[2]) ||
           surf_seg_tri(B[(sj + 1) % 3], B[(sj + 2) % 3], A[0], A[1], A[2]);
  /* shared edge: the other corners c (of t) and d (of u) */
  const double *a = A[ti[0]], *b = A[ti[1]];
  const double *c = A[3 - ti[0] - ti[1]], *d = B[3 - uj[0] - uj[1]];
  if (orient(a, b, c, d)) return 0;
  double e[3];
  if (apex(a, b, c, e)) return 1;
  return orient(a, b, e, c) * orient(a, b, e, d) > 0;
}

int surf_tri_tri(const struct surface *s, int t, int u)
{
  return surf_tri_tri_v(s->xyz, s->tri + 3 * t, s->tri + 3 * u);
}

/* ---- surf_check ---- */

struct hedge {
  int a, b; /* undirected key a < b */
  int t;    /* triangle */
  int k;    /* corner: the edge runs tri[k] -> tri[k+1] */
};

static int hedge_cmp(const void *x, const void *y)
{
  const struct hedge *p = x, *q = y;
  if (p->a != q->a) return p->a < q->a ? -1 : 1;
  if (p->b != q->b) return p->b < q->b ? -1 : 1;
  return (p->t > q->t) - (p->t < q->t);
}

static int uf_find(int *p, int x)
{
  while (p[x] != x) {
    p[x] = p[p[x]];
    x = p[x];
  }
  return x;
}

/* Winding number of closed component (triangles listed in ts[0..n)) about point x, through the
 * solid angle of each triangle (Van Oosterom & Strackee 1983, tan(omega/2) formula). */
static double winding(const struct surface *s, const int *ts, int n, const double *x)
{
  double w = 0;
  for (int i = 0; i < n; i++) {
    const int *f = s->tri + 3 * ts[i];
    double a[3], b[3], c[3];
    for (int k = 0; k < 3; k++) {
      a[k] = s->xyz[3 * (size_t)f[0] + k] - x[k];
      b[k] = s->xyz[3 * (size_t)f[1] + k] - x[k];
      c[k] = s->xyz[3 * (size_t)f[2] + k] - x[k];
    }
    double la = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    double lb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
    double lc = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
    double det = a[0] * (b[1] * c[2] - b[2] * c[1]) + a[1] * (b[2] * c[0] - b[0] * c[2]) +
                 a[2] * (b[0] * c[1] - b[1] * c[0]);
    double ab = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    double ac = a[0] * c[0] + a[1] * c[1] + a[2] * c[2];
    double bc = b[0] * c[0] + b[1] * c[1] + b[2] * c[2];
    w += 2.0 * atan2(det, la * lb * lc + ab * lc + ac * lb + bc * la);
  }
  return w / (4.0 * M_PI);
}

static long self_intersections(const struct surface *s, int *rc)
{
  struct tgrid g;
  long found = 0;
  double *box = malloc(6 * (size_t)s->nt * sizeof(double) + 1);
  *rc = box ? tgrid_build(&g, s) : TP_ENOMEM;
  if (*rc) {
    if (box) tgrid_free(&g);
    free(box);
    return 0;
  }
  for (int t = 0; t < s->nt; t++) tgrid_tri_box(s, t, box + 6 * (size_t)t, box + 6 * (size_t)t + 3);
  size_t nc = (size_t)g.n[0] * g.n[1] * g.n[2];
  for (size_t c = 0; c < nc; c++) {
    int cx = (int)(c % (size_t)g.n[0]), cy = (int)(c / (size_t)g.n[0] % (size_t)g.n[1]),
        cz = (int)(c / ((size_t)g.n[0] * g.n[1]));
    for (int i = g.start[c]; i < g.start[c + 1]; i++) {
      int t = g.item[i];
      const double *tl = box + 6 * (size_t)t, *th = tl + 3;
      for (int j = i + 1; j < g.start[c + 1]; j++) {
        int u = g.item[j];
        const double *ul = box + 6 * (size_t)u, *uh = ul + 3;
        double m[3];
        int sep = 0;
        for (int k = 0; k < 3; k++) {
          if (tl[k] > uh[k] || ul[k] > th[k]) sep = 1;
          m[k] = fmax(tl[k], ul[k]);
        }
        if (sep) continue;
        if (tgrid_cell(&g, m[0], 0) != cx || tgrid_cell(&g, m[1], 1) != cy ||
            tgrid_cell(&g, m[2], 2) != cz)
          continue;
        if (surf_tri_tri(s, t, u)) found++;
      }
    }
  }
  tgrid_free(&g);
  free(box);
  return found;
}

/* Parity of the number of times the ray from p along +x crosses triangles of components other
 * than c (the grid lists every triangle in each cell its box touches, so the ray's row of cells
 * holds every candidate). Floating point, with a margin: returns -1 when the ray passes too close
 * to an edge, a vertex or a triangle's plane to decide, and the caller tries another ray. */
static int ray_parity(const struct surface *s, const struct tgrid *g, const int *cid, int c,
                      const double *p, int *stamp, int mark)
{
  int cy = tgrid_cell(g, p[1], 1), cz = tgrid_cell(g, p[2], 2), cx = tgrid_cell(g, p[0], 0);
  int cross = 0;
  double scale = g->h * (g->n[0] + g->n[1] + g->n[2]) + fabs(p[0]) + fabs(p[1]) + fabs(p[2]);
  double eps = 1e-10 * scale * scale, xeps = 1e-10 * scale;
  for (int x = cx; x < g->n[0]; x++) {
    size_t cell = (size_t)x + (size_t)g->n[0] * ((size_t)cy + (size_t)g->n[1] * cz);
    for (int i = g->start[cell]; i < g->start[cell + 1]; i++) {
      int t = g->item[i];
      if (cid[t] == c || stamp[t] == mark) continue;
      stamp[t] = mark;
      const double *A = s->xyz + 3 * (size_t)s->tri[3 * (size_t)t],
                   *B = s->xyz + 3 * (size_t)s->tri[3 * (size_t)t + 1],
                   *C = s->xyz + 3 * (size_t)s->tri[3 * (size_t)t + 2];
      /* edge functions in the (y, z) plane */
      double e0 = (B[1] - A[1]) * (p[2] - A[2]) - (B[2] - A[2]) * (p[1] - A[1]);
      double e1 = (C[1] - B[1]) * (p[2] - B[2]) - (C[2] - B[2]) * (p[1] - B[1]);
      double e2 = (A[1] - C[1]) * (p[2] - C[2]) - (A[2] - C[2]) * (p[1] - C[1]);
      int pos = (e0 > eps) + (e1 > eps) + (e2 > eps), neg = (e0 < -eps) + (e1 < -eps) + (e2 < -eps);
      if (pos && neg) continue; /* clearly outside */
      if (pos + neg < 3) return -1; /* on an edge or vertex, or the triangle is edge-on */
      double w = e0 + e1 + e2;     /* barycentrics: e1/w at A, e2/w at B, e0/w at C */
      double xh = (e1 * A[0] + e2 * B[0] + e0 * C[0]) / w;
      if (fabs(xh - p[0]) <= xeps) return -1;
      if (xh > p[0]) cross++;
    }
  }
  return cross & 1;
}

/* Triangles whose indices are out of range or repeated (an error at once), and degenerate
 * (collinear) ones, counted into r. */
static int check_triangles(const struct surface *s, struct surf_report *r, char *err, size_t errlen)
{
  size_t nt = (size_t)s->nt;
  for (size_t t = 0; t < nt; t++) {
    const int *f = s->tri + 3 * t;
    int bad = 0;
    for (int k = 0; k < 3; k++)
      if (f[k] < 0 || f[k] >= s->nv) bad = 1;
    if (!bad && (f[0] == f[1] || f[1] == f[2] || f[0] == f[2])) bad = 1;
    if (bad) r->bad_index++;
    else if (degenerate(s->xyz + 3 * (size_t)f[0], s->xyz + 3 * (size_t)f[1],
                        s->xyz + 3 * (size_t)f[2]))
      r->degenerate++;
  }
  if (r->bad_index)
    return tp_fail(err, errlen, TP_ESURFACE, "%ld triangles with invalid or repeated vertex indices", r->bad_index);
  return 0;
}

/* Edges by sorting the half-edges: nbr[3 t + k] the triangle across edge k of t (-1 unless the
 * edge has exactly two consistently oriented triangles); the open, non-manifold and
 * inconsistent edges counted into r. */
static int link_edges(const struct surface *s, struct surf_report *r, int *nbr)
{
  size_t nt = (size_t)s->nt, ne3 = 3 * nt;
  struct hedge *h = malloc(ne3 * sizeof *h);
  if (!h) return TP_ENOMEM;
  for (size_t t = 0; t < nt; t++)
    for (int k = 0; k < 3; k++) {
      int a = s->tri[3 * t + k], b = s->tri[3 * t + (k + 1) % 3];
      struct hedge e = {a < b ? a : b, a < b ? b : a, (int)t, k};
      h[3 * t + k] = e;
      nbr[3 * t + k] = -1;
    }
  qsort(h, ne3, sizeof *h, hedge_cmp);
  for (size_t i = 0; i < ne3;) {
    size_t j = i;
    while (j < ne3 && h[j].a == h[i].a && h[j].b == h[i].b) j++;
    r->edges++;
    if (j - i == 1) r->open_edges++;
    else if (j - i > 2) r->nonmanifold_edges++;
    else {
      int d0 = s->tri[3 * h[i].t + h[i].k], d1 = s->tri[3 * h[i + 1].t + h[i + 1].k];
      if (d0 == d1) r->inconsistent_edges++;
      else {
        nbr[3 * h[i].t + h[i].k] = h[i + 1].t;
        nbr[3 * h[i + 1].t + h[i + 1].k] = h[i].t;
      }
    }
    i = j;
  }
  free(h);
  return 0;
}

/* Fans around each vertex (corner (t,k) -> corner of vertex tri[k] in nbr across edge k): a
 * vertex with more than one is non-manifold, counted into r. */
static int count_fans(const struct surface *s, struct surf_report *r, const int *nbr)
{
  size_t ne3 = 3 * (size_t)s->nt;
  int *cyc = calloc((size_t)s->nv + 1, sizeof *cyc);
  uint8_t *seen = calloc(ne3 + 1, 1);
  if (!cyc || !seen) {
    free(cyc);
    free(seen);
    return TP_ENOMEM;
  }
  for (size_t c = 0; c < ne3; c++) {
    if (seen[c]) continue;
    int v = s->tri[c];
    cyc[v]++;
    size_t x = c;
    while (!seen[x]) {
      seen[x] = 1;
      int t2 = nbr[x];
      size_t y = 3 * (size_t)t2;
      while (s->tri[y] != v) y++;
      x = y;
    }
  }
  for (int v = 0; v < s->nv; v++)
    if (cyc[v] > 1) r->nonmanifold_vertices++;
  free(cyc);
  free(seen);
  return 0;
}

/* The connected components of a closed manifold surface, their triangles grouped */
struct comps {
  int nc;
  int *cid;    /* owned: per triangle, its component 0..nc-1 */
  int *order;  /* owned: triangles grouped by component */
  int *cstart; /* owned: component c is order[cstart[c] .. cstart[c + 1]) */
};

static void comps_free(struct comps *cp)
{
  free(cp->cid);
  free(cp->order);
  free(cp->cstart);
  memset(cp, 0, sizeof *cp);
}

/* Components by union-find over nbr, numbered in triangle order; their count and the total
 * genus (per component chi = V - E + F with E = 3F/2) into r. vseen: nv ints of scratch. */
static int find_components(const struct surface *s, struct surf_report *r, const int *nbr, int *vseen,
                           struct comps *cp)
{
  size_t nt = (size_t)s->nt, ne3 = 3 * nt;
  int *uf = malloc(nt * sizeof *uf);
  if (!uf) return TP_ENOMEM;
  for (size_t t = 0; t < nt; t++) uf[t] = (int)t;
  for (size_t c = 0; c < ne3; c++) {
    int a = uf_find(uf, (int)(c / 3)), b = uf_find(uf, nbr[c]);
    if (a != b) uf[a < b ? b : a] = a < b ? a : b;
  }
  int nc = 0;
  for (size_t t = 0; t < nt; t++) {
    int root = uf_find(uf, (int)t);
    if (root == (int)t) nc++;
  }
  r->components = cp->nc = nc;
  int *cid = cp->cid = malloc(nt * sizeof *cid);
  int *order = cp->order = malloc(nt * sizeof *order);
  int *cstart = cp->cstart = calloc((size_t)nc + 1, sizeof *cstart);
  if (!cid || !order || !cstart) {
    free(uf);
    return TP_ENOMEM;
  }
  int next = 0;
  for (size_t t = 0; t < nt; t++) cid[t] = -1;
  for (size_t t = 0; t < nt; t++) {
    int root = uf_find(uf, (int)t);
    if (cid[root] < 0) cid[root] = next++;
    cid[t] = cid[root];
  }
  for (size_t t = 0; t < nt; t++) cstart[cid[t] + 1]++;
  for (int c = 0; c < nc; c++) cstart[c + 1] += cstart[c];
  int *fill = uf; /* reuse */
  for (int c = 0; c < nc; c++) fill[c] = cstart[c];
  for (size_t t = 0; t < nt; t++) order[fill[cid[t]]++] = (int)t;
  free(uf);
  for (int v = 0; v < s->nv; v++) vseen[v] = -1;
  long gsum = 0;
  for (int c = 0; c < nc; c++) {
    long V = 0, F = cstart[c + 1] - cstart[c];
    for (int i = cstart[c]; i < cstart[c + 1]; i++)
      for (int k = 0; k < 3; k++) {
        int v = s->tri[3 * (size_t)order[i] + k];
        if (vseen[v] != c) {
          vseen[v] = c;
          V++;
        }
      }
    long chi = V - 3 * F / 2 + F;
    gsum += (2 - chi) / 2;
  }
  r->genus = (int)gsum;
  return 0;
}

/* Orientation per component: its signed volume against its nesting depth (the parity of a ray's
 * crossings of the other components, or their winding numbers when every ray is degenerate).
 * Inward components counted into r and, when flip is not NULL, their triangles marked. */
static int orient_components(const struct surface *s, struct surf_report *r, const struct comps *cp, uint8_t *flip)
{
  size_t nt = (size_t)s->nt;
  int nc = cp->nc;
  const int *cid = cp->cid, *order = cp->order, *cstart = cp->cstart;
  double o[3];
  bbox_center(s, o);
  double *cvol = calloc((size_t)nc + 1, sizeof *cvol);
  double (*blo)[3] = malloc((size_t)nc * sizeof *blo), (*bhi)[3] = malloc((size_t)nc * sizeof *bhi);
  if (!cvol || !blo || !bhi) {
    free(cvol);
    free(blo);
    free(bhi);
    return TP_ENOMEM;
  }
  for (int c = 0; c < nc; c++) {
    for (int k = 0; k < 3; k++) {
      blo[c][k] = DBL_MAX;
      bhi[c][k] = -DBL_MAX;
    }
    for (int i = cstart[c]; i < cstart[c + 1]; i++) {
      const int *f = s->tri + 3 * (size_t)order[i];
      cvol[c] += tri_vol6(s->xyz + 3 * (size_t)f[0], s->xyz + 3 * (size_t)f[1],
                          s->xyz + 3 * (size_t)f[2], o);
      for (int q = 0; q < 3; q++)
        for (int k = 0; k < 3; k++) {
          double x = s->xyz[3 * (size_t)f[q] + k];
          if (x < blo[c][k]) blo[c][k] = x;
          if (x > bhi[c][k]) bhi[c][k] = x;
        }
    }
  }
  struct tgrid g;
  int *stamp = calloc(nt, sizeof *stamp), mark = 0;
  int grc = stamp ? tgrid_build(&g, s) : TP_ENOMEM;
  if (grc) {
    if (stamp) tgrid_free(&g);
    free(stamp);
    free(cvol);
    free(blo);
    free(bhi);
    return TP_ENOMEM;
  }
  for (int c = 0; c < nc; c++) {
    int depth = 0, maybe = 0;
    for (int d = 0; d < nc && !maybe; d++) {
      if (d == c) continue;
      int inside_box = 1;
      for (int k = 0; k < 3; k++)
        if (blo[c][k] < blo[d][k] || bhi[c][k] > bhi[d][k]) inside_box = 0;
      maybe = inside_box;
    }
    if (maybe) {
      /* rays from triangle centroids of c; the winding number if every ray is degenerate */
      int par = -1, n = cstart[c + 1] - cstart[c];
      for (int tr = 0; tr < 16 && par < 0; tr++) {
        const int *f = s->tri + 3 * (size_t)order[cstart[c] + (int)((long)tr * 7919 % n)];
        double p[3];
        for (int k = 0; k < 3; k++)
          p[k] = (s->xyz[3 * (size_t)f[0] + k] + 2 * s->xyz[3 * (size_t)f[1] + k] +
                  4 * s->xyz[3 * (size_t)f[2] + k]) / 7;
        par = ray_parity(s, &g, cid, c, p, stamp, ++mark);
      }
      if (par >= 0) depth = par;
      else {
        const double *x = s->xyz + 3 * (size_t)s->tri[3 * (size_t)order[cstart[c]]];
        for (int d = 0; d < nc; d++) {
          if (d == c) continue;
          double w = winding(s, order + cstart[d], cstart[d + 1] - cstart[d], x);
          if (fabs(w) > 0.5) depth++;
        }
      }
    }
    if ((cvol[c] > 0) != (depth % 2 == 0)) {
      r->inward_components++;
      if (flip)
        for (int i = cstart[c]; i < cstart[c + 1]; i++) flip[order[i]] = 1;
    }
  }
  tgrid_free(&g);
  free(stamp);
  free(cvol);
  free(blo);
  free(bhi);
  return 0;
}

/* surf_check, and when flip is not NULL, flip[t] = 1 for each triangle of an inward component:
 * triangles, edges, vertex fans, components and genus, area and volume, self-intersection,
 * orientation, in that order; the first that fails is the error. */
static int check(const struct surface *s, struct surf_report *r, char *err, size_t errlen,
                 uint8_t *flip)
{
  int *nbr = NULL, *vseen = NULL;
  struct comps cp = {0};
  int rc = 0;
  memset(r, 0, sizeof *r);
  r->nt = s->nt;
  r->self_intersections = -1;
  size_t nt = (size_t)s->nt, ne3 = 3 * nt;
  if (s->nt <= 0) {
    return tp_fail(err, errlen, TP_ESURFACE, "surface has no triangles");
  }
  if ((rc = check_triangles(s, r, err, errlen))) return rc;
  nbr = malloc(ne3 * sizeof *nbr);
  vseen = malloc(((size_t)s->nv + 1) * sizeof *vseen);
  if (!nbr || !vseen) {
    rc = TP_ENOMEM;
    goto fail;
  }
  if ((rc = link_edges(s, r, nbr))) goto fail;
  /* vertices used */
  for (int v = 0; v < s->nv; v++) vseen[v] = 0;
  for (size_t i = 0; i < ne3; i++) vseen[s->tri[i]] = 1;
  for (int v = 0; v < s->nv; v++) r->nv += vseen[v];
  r->euler = r->nv - (int)r->edges + s->nt;
  if (r->open_edges || r->nonmanifold_edges || r->inconsistent_edges) {
    rc = tp_fail(err, errlen, TP_ESURFACE, "%ld open, %ld non-manifold and %ld inconsistently oriented edges",
             r->open_edges, r->nonmanifold_edges, r->inconsistent_edges);
    goto fail;
  }
  if ((rc = count_fans(s, r, nbr))) goto fail;
  if (r->nonmanifold_vertices) {
    rc = tp_fail(err, errlen, TP_ESURFACE, "%ld vertices where two or more fans touch", r->nonmanifold_vertices);
    goto fail;
  }
  if (r->degenerate) {
    rc = tp_fail(err, errlen, TP_ESURFACE, "%ld degenerate (collinear) triangles", r->degenerate);
    goto fail;
  }
  if ((rc = find_components(s, r, nbr, vseen, &cp))) goto fail;
  r->area = surf_area(s);
  r->volume = surf_volume(s);
  /* self-intersection */
  r->self_intersections = self_intersections(s, &rc);
  if (rc) goto fail;
  if ((rc = orient_components(s, r, &cp, flip))) goto fail;
  if (r->self_intersections > 0) {
    rc = tp_fail(err, errlen, TP_ESELFX, "%ld pairs of triangles intersect", r->self_intersections);
  } else if (r->inward_components) {
    rc = tp_fail(err, errlen, TP_ESURFACE, "%d of %d components face inward", r->inward_components, cp.nc);
  }

fail:
  if (rc == TP_ENOMEM) tp_fail(err, errlen, rc, "out of memory");
  free(nbr);
  free(vseen);
  comps_free(&cp);
  return rc;
}

int surf_check(const struct surface *s, struct surf_report *r, char *err, size_t errlen)
{
  return check(s, r, err, errlen, NULL);
}

int surf_orient_outward(struct surface *s, int *flipped, char *err, size_t errlen)
{
  struct surf_report r;
  uint8_t *flip = calloc((size_t)(s->nt > 0 ? s->nt : 1), 1);
  *flipped = 0;
  if (!flip) {
    return tp_fail(err, errlen, TP_ENOMEM, "out of memory");
  }
  int rc = check(s, &r, err, errlen, flip);
  if (rc == 0 || (rc == TP_ESURFACE && r.inward_components > 0 && r.self_intersections == 0)) {
    for (int t = 0; t < s->nt; t++)
      if (flip[t]) {
        int x = s->tri[3 * (size_t)t + 1];
        s->tri[3 * (size_t)t + 1] = s->tri[3 * (size_t)t + 2];
        s->tri[3 * (size_t)t + 2] = x;
      }
    *flipped = r.inward_components;
    rc = 0;
  }
  free(flip);
  return rc;
}
