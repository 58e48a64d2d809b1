/* cdt: surface -> tetrahedral mesh of the enclosed region (see cdt.h): the Delaunay tetrahedra of
 * the surface points, boundary recovery by Steiner points on the surface, colouring by parity,
 * quality (tetq.c), extraction.
 *
 * DESIGN. The subfaces, their edge hash and the searches of a vertex's star are the mesher's state
 * (cst.h), which tetq.c uses too; cdt_mesh_surface runs the stages in order (Delaunay, recovery,
 * colouring, tetq_improve, extraction) and none calls back into another. The recovery queue holds
 * subfaces that may be missing: at the start all of them; later, those an insertion's cavity
 * destroyed (faces between two cavity tets) and those an insertion created. A missing subface is
 * recovered by splitting its longest missing edge at the midpoint (both subfaces on that edge are
 * halved), or, when its edges are all present, by inserting its circumcentre (or splitting the edge
 * the circumcentre is closest to when it falls outside the triangle's inner part; a point of a
 * facet-interior edge that would fall very near a facet edge splits that edge instead, split_edge);
 * each split is a Delaunay insertion, so the triangulation stays Delaunay and the recovered
 * boundary is a conforming subdivision. The paper recovers by flips first; in a
 * Delaunay-conforming scheme a flip would break the Delaunay property that the colouring and the
 * later refinement rely on, so Steiner points on the surface do all of it. Memory: once coloured, the outside tets, the subfaces and their
 * hash are freed before the quality stage (drop_outside); the bench's bar is the whole command's
 * peak. */
#include "clock.h"
#include "cdt.h"

#include <assert.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cst.h"
#include "geom.h"
#include "pred.h"
#include "tetq.h"
#include "tp_err.h"

#define D (&c->d)
#define PX(v) (c->d.xyz + 3 * (size_t)(v))

static int insert_point(struct cst *c, const double p[3], int hint, int surface)
{
  struct dt3 *d = D;
  int v = dt3_push_vertex(d, p);
  if (v < 0) return v;
  int t = dt3_locate(d, p, hint);
  int r = dt3_cavity(d, v, t);
  if (r) {
    dt3_pop_vertex(d);
    return r > 0 ? TP_ERECOVER : r; /* a Steiner point on an existing vertex: no progress */
  }
  /* subfaces between two cavity tets are destroyed by the insertion: check them again later */
  uint32_t in = d->stamp;
  for (int h = 0; h < d->ncav; h++) {
    int ct = d->cav[h];
    for (int i = 0; i < 4; i++) {
      int u = TN(ct)[i] >> 2;
      if (u < ct || d->mark[u] != in) continue;
      const int *q = TV(ct);
      int w[3], n = 0;
      for (int k = 0; k < 4; k++)
        if (k != i) w[n++] = q[k];
      if (w[0] < 0 || w[1] < 0 || w[2] < 0) continue;
      int s = cst_sub_lookup(c, w[0], w[1], w[2]);
      if (s < 0) continue;
      if (dt3__grow((void **)&c->queue, &c->qcap, c->nq + 1, sizeof(int))) return TP_ENOMEM;
      c->queue[c->nq++] = s;
    }
  }
  for (int h = 0; h < d->ncav; h++) cst_unqueue(c, d->cav[h]);
  if ((r = dt3_commit(d, v))) return r;
  if (cst_grow_bnd(c, v + 1)) return TP_ENOMEM;
  c->bnd[v] = (uint8_t)(surface != 0);
  if (c->colcap) { /* keep the colouring: a new tet has its outer neighbour's colour, flipped
                    * when the face between them is a subface */
    if (cst_grow_col(c)) return TP_ENOMEM;
    for (int j = 0; j < d->nbnd; j++) {
      int s = d->bnd[j];
      const int *q = TV(s);
      int i = q[0] == v ? 0 : q[1] == v ? 1 : q[2] == v ? 2 : 3;
      int o = TN(s)[i] >> 2;
      c->col[s] = c->col[o] < 0 ? -1 : (int8_t)(c->col[o] ^ cst_face_is_sub(c, s, i));
    }
  }
  c->steiner++;
  if (surface) c->steiner_surface++;
  return v;
}

/* is d strictly inside the circumcircle of the (coplanar) triangle abc? floating point: it only
 * chooses a facet's triangulation, the 3D triangulation is checked exactly afterwards */
static int in_circle(const double *a, const double *b, const double *e, const double *d)
{
  double cc[3];
  if (geom_tri_circumcentre(a, b, e, cc)) return 0;
  double r2 = 0, d2 = 0;
  for (int k = 0; k < 3; k++) {
    r2 += (a[k] - cc[k]) * (a[k] - cc[k]);
    d2 += (d[k] - cc[k]) * (d[k] - cc[k]);
  }
  return d2 < r2 * (1 - 1e-9);
}

static void tri_normal(const double *a, const double *b, const double *e, double *n)
{
  double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, w[3] = {e[0] - a[0], e[1] - a[1], e[2] - a[2]};
  n[0] = u[1] * w[2] - u[2] * w[1];
  n[1] = u[2] * w[0] - u[0] * w[2];
  n[2] = u[0] * w[1] - u[1] * w[0];
}
/* the flip of (m,x,y),(y,x,z) to (m,x,z),(m,z,y) keeps both new triangles clearly positive in
 * the facet's plane (the quad is convex); guards the floating-point in-circle */
static int convex_flip(struct cst *c, int m, int x, int y, int z)
{
  double n0[3], n1[3], n2[3];
  tri_normal(PX(m), PX(x), PX(y), n0);
  tri_normal(PX(m), PX(x), PX(z), n1);
  tri_normal(PX(m), PX(z), PX(y), n2);
  double l0 = sqrt(n0[0] * n0[0] + n0[1] * n0[1] + n0[2] * n0[2]);
  double d1 = n0[0] * n1[0] + n0[1] * n1[1] + n0[2] * n1[2];
  double d2 = n0[0] * n2[0] + n0[1] * n2[1] + n0[2] * n2[2];
  double l1 = sqrt(n1[0] * n1[0] + n1[1] * n1[1] + n1[2] * n1[2]);
  double l2 = sqrt(n2[0] * n2[0] + n2[1] * n2[1] + n2[2] * n2[2]);
  return d1 > 1e-6 * l0 * l1 && d2 > 1e-6 * l0 * l2;
}

/* Lawson flips inside facets from the subfaces on the flip stack, so that each input triangle's
 * subdivision stays the 2D Delaunay triangulation of its points: the faces a conforming 3D
 * Delaunay triangulation can hold. Only edges between two subfaces of the same facet flip. */
static int lawson(struct cst *c)
{
  int guard = 0;
  while (c->nfl > 0) {
    int s1 = c->fl[--c->nfl];
    if (c->sf[s1].f < 0) continue;
    if (++guard > 1000000) return 0; /* cannot happen with a consistent in-circle; be safe */
    for (int k = 0; k < 3; k++) {
      const int *q = c->sf[s1].v;
      int m = q[k], x = q[(k + 1) % 3], y = q[(k + 2) % 3];
      struct cst_eent *en = cst_eh_get(c, x, y, 0);
      if (!en) continue;
      int s2 = CST_ES(en->s0) == s1 ? CST_ES(en->s1) : CST_ES(en->s0);
      if (s2 < 0 || c->sf[s2].f < 0 || c->sf[s2].f != c->sf[s1].f) continue;
      const int *w = c->sf[s2].v;
      int z = w[0] != x && w[0] != y ? w[0] : w[1] != x && w[1] != y ? w[1] : w[2];
      if (!in_circle(PX(m), PX(x), PX(y), PX(z)) || !convex_flip(c, m, x, y, z)) continue;
      struct cst_eent *ex = cst_eh_get(c, m, z, 0);
      if (ex) continue; /* never duplicate an edge */
      int f = c->sf[s1].f, r;
      cst_sub_kill(c, s1);
      cst_sub_kill(c, s2);
      if ((r = cst_sub_add(c, m, x, z, f)) || (r = cst_sub_add(c, m, z, y, f))) return r;
      break;
    }
  }
  return 0;
}

/* Ruppert's rule for facet-interior edges (split_edge) acts only where recovery descends: a split
 * point within RUPPERT_NEAR x its length of the facet edge it encroaches (a flat subface against
 * that edge). Elsewhere recovery is the plain one: the shared surfaces' meshes and the CT masks'
 * are the same with it, also at 1/8 (without the nearness bound, encroachment alone, they change,
 * and the mr-brain CSF fails at a vertex where its surface pleats). */
#define RUPPERT_NEAR (1.0 / 16)
/* is p within eps |uw| of the line through u and w? */
static int near_line(const double *u, const double *w, const double *p, double eps)
{
  double e[3], q[3], ee = 0, qe = 0, qq = 0;
  for (int k = 0; k < 3; k++) {
    e[k] = w[k] - u[k];
    q[k] = p[k] - u[k];
    ee += e[k] * e[k];
    qe += q[k] * e[k];
    qq += q[k] * q[k];
  }
  double h2 = qq - qe * qe / ee;
  return h2 < eps * eps * ee;
}

/* split the surface edge (a,b) near its midpoint and halve the subfaces on it */
static int split_edge(struct cst *c, int a, int b)
{
  struct cst_eent *en = cst_eh_get(c, a, b, 0);
  if (!en) return TP_EINTERNAL;
  int s[2] = {CST_ES(en->s0), CST_ES(en->s1)};
  /* near, not at, the midpoint: voxel surfaces are full of coplanar cocircular points, and exact
   * midpoints keep landing on their symmetry centres (the other diagonal of a square, a grid
   * line), where the perturbed Delaunay choice may miss the new halves again */
  double tpar = 0.45 + 0.1 * dt3_unit(&c->rng), m[3];
  /* concentric shells (Ruppert; Shewchuk): on an edge with exactly one input-vertex end, split at a
   * power-of-two distance from that vertex, so that the edges around a small-angle vertex are cut
   * at equal radii and the new points do not encroach on each other without end */
  int ia = a < c->bndcap && c->bnd[a] == 1, ib = b < c->bndcap && c->bnd[b] == 1;
  if (ia != ib) {
    double L = 0;
    for (int k = 0; k < 3; k++) L += (PX(b)[k] - PX(a)[k]) * (PX(b)[k] - PX(a)[k]);
    L = sqrt(L);
    double p2 = exp2(floor(log2(L * 2.0 / 3.0))); /* in [L/3, 2L/3] */
    tpar = ia ? p2 / L : 1.0 - p2 / L;
  }
  for (int k = 0; k < 3; k++) m[k] = PX(a)[k] + tpar * (PX(b)[k] - PX(a)[k]);
  /* Ruppert's rule for an edge inside a facet (not a constraint: Lawson flips choose it): a point
   * on it that encroaches a facet edge of its two subfaces (lies in that edge's diametral ball)
   * splits that edge instead. Otherwise a flat subface against a facet edge, its missing interior
   * edges split again and again, puts its new points ever nearer the facet edge, and never
   * recovers (the mr-brain CSF: points 1e-4 mm off an input edge, halving until two coincide) */
  if (s[0] >= 0 && s[1] >= 0 && c->sf[s[0]].f == c->sf[s[1]].f)
    for (int j = 0; j < 2; j++) {
      const int *q = c->sf[s[j]].v;
      for (int k = 0; k < 3; k++) {
        int u = q[k], w = q[(k + 1) % 3];
        if ((u == a && w == b) || (u == b && w == a)) continue;
        struct cst_eent *ue = cst_eh_get(c, u, w, 0);
        int nx = !ue ? -1 : CST_ES(ue->s0) == s[j] ? CST_ES(ue->s1) : CST_ES(ue->s0);
        if (nx >= 0 && c->sf[nx].f == c->sf[s[j]].f) continue; /* facet-interior too */
        double r2 = 0, d2 = 0;
        for (int x = 0; x < 3; x++) {
          double mid = 0.5 * (PX(u)[x] + PX(w)[x]);
          r2 += 0.25 * (PX(u)[x] - PX(w)[x]) * (PX(u)[x] - PX(w)[x]);
          d2 += (m[x] - mid) * (m[x] - mid);
        }
        if (d2 < r2 && near_line(PX(u), PX(w), m, RUPPERT_NEAR)) return split_edge(c, u, w);
      }
    }
  int v = insert_point(c, m, c->d.v2t[a], 1);
  if (v < 0) return v;
  double dir[3] = {PX(b)[0] - PX(a)[0], PX(b)[1] - PX(a)[1], PX(b)[2] - PX(a)[2]};
  if (cst_set_con(c, v, 2, dir)) return TP_ENOMEM;
  for (int j = 0; j < 2; j++) {
    if (s[j] < 0) continue;
    int q[3];
    memcpy(q, c->sf[s[j]].v, sizeof q);
    int k = 0;
    while (!((q[k] == a && q[(k + 1) % 3] == b) || (q[k] == b && q[(k + 1) % 3] == a))) k++;
    int x = q[k], y = q[(k + 1) % 3], z = q[(k + 2) % 3], f = c->sf[s[j]].f;
    cst_sub_kill(c, s[j]);
    int r;
    if ((r = cst_sub_add(c, x, v, z, f)) || (r = cst_sub_add(c, v, y, z, f))) return r;
  }
  return lawson(c);
}

/* barycentric coordinates of p in triangle (p0,p1,p2), along its normal */
static void bary(const double *p0, const double *p1, const double *p2, const double *p, double *lam)
{
  double u[3], w[3], nrm[3];
  for (int k = 0; k < 3; k++) {
    u[k] = p1[k] - p0[k];
    w[k] = p2[k] - p0[k];
  }
  nrm[0] = u[1] * w[2] - u[2] * w[1];
  nrm[1] = u[2] * w[0] - u[0] * w[2];
  nrm[2] = u[0] * w[1] - u[1] * w[0];
  double n2 = nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2];
  const double *P[3] = {p0, p1, p2};
  for (int i = 0; i < 3; i++) {
    const double *a = P[(i + 1) % 3], *b = P[(i + 2) % 3];
    double e1[3], e2[3];
    for (int k = 0; k < 3; k++) {
      e1[k] = b[k] - a[k];
      e2[k] = p[k] - a[k];
    }
    double cr[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                    e1[0] * e2[1] - e1[1] * e2[0]};
    lam[i] = n2 > 0 ? (cr[0] * nrm[0] + cr[1] * nrm[1] + cr[2] * nrm[2]) / n2 : -1;
  }
}

/* Split subface s: insert its circumcentre into the subface of the same facet that holds it
 * (walking across the facet's interior edges); when the walk would leave the facet, the
 * circumcentre encroaches that facet edge, which is split instead (Ruppert's rule). */
static int split_sub(struct cst *c, int s)
{
  const int *q0 = c->sf[s].v;
  double cc[3];
  if (geom_tri_circumcentre(PX(q0[0]), PX(q0[1]), PX(q0[2]), cc)) return TP_ESURFACE;
  int cur = s;
  for (int step = 0; step < 200; step++) {
    const int *q = c->sf[cur].v;
    double lam[3];
    bary(PX(q[0]), PX(q[1]), PX(q[2]), cc, lam);
    int im = 0;
    for (int i = 1; i < 3; i++)
      if (lam[i] < lam[im]) im = i;
    if (lam[im] >= 0.02) { /* inside, not too near an edge */
      /* a facet edge whose diametral circle holds the circumcentre is split instead */
      for (int k = 0; k < 3; k++) {
        int a = q[k], b = q[(k + 1) % 3];
        struct cst_eent *en = cst_eh_get(c, a, b, 0);
        int nx = !en ? -1 : CST_ES(en->s0) == cur ? CST_ES(en->s1) : CST_ES(en->s0);
        if (nx >= 0 && c->sf[nx].f == c->sf[cur].f) continue; /* facet-interior edge */
        double r2 = 0, d2 = 0;
        for (int x = 0; x < 3; x++) {
          double mid = 0.5 * (PX(a)[x] + PX(b)[x]);
          r2 += 0.25 * (PX(a)[x] - PX(b)[x]) * (PX(a)[x] - PX(b)[x]);
          d2 += (cc[x] - mid) * (cc[x] - mid);
        }
        if (d2 < r2) return split_edge(c, a, b);
      }
      int t[3] = {q[0], q[1], q[2]}, f = c->sf[cur].f;
      int v = insert_point(c, cc, c->d.v2t[t[0]], 1);
      if (v < 0) return v;
      double u[3], w[3];
      for (int k = 0; k < 3; k++) {
        u[k] = PX(t[1])[k] - PX(t[0])[k];
        w[k] = PX(t[2])[k] - PX(t[0])[k];
      }
      double nrm[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
      if (cst_set_con(c, v, 3, nrm)) return TP_ENOMEM;
      cst_sub_kill(c, cur);
      int r;
      if ((r = cst_sub_add(c, t[0], t[1], v, f)) || (r = cst_sub_add(c, t[1], t[2], v, f)) ||
          (r = cst_sub_add(c, t[2], t[0], v, f)))
        return r;
      return lawson(c);
    }
    int a = q[(im + 1) % 3], b = q[(im + 2) % 3];
    struct cst_eent *en = cst_eh_get(c, a, b, 0);
    int nx = !en ? -1 : CST_ES(en->s0) == cur ? CST_ES(en->s1) : CST_ES(en->s0);
    if (lam[im] >= 0 || nx < 0 || c->sf[nx].f != c->sf[cur].f)
      return split_edge(c, a, b); /* near or beyond a facet edge (or a sliver): split it */
    cur = nx;
  }
  return split_edge(c, q0[0], q0[1]);
}

/* DT3_CHECKS: every live subface is a face of a live tet (read only: a star search would move
 * the walk hints and the stamps, and so the mesh) */
static void check_recovered(const struct cst *c)
{
  const struct dt3 *d = D;
  uint8_t *seen = calloc((size_t)c->nsf + 1, 1);
  if (!seen) return;
  for (int t = 0; t < d->nt; t++) {
    const int *q = TV(t);
    if (q[0] == DT3_DEAD) continue;
    for (int i = 0; i < 4; i++) {
      int w[3], n = 0;
      for (int k = 0; k < 4; k++)
        if (k != i && q[k] >= 0) w[n++] = q[k];
      int s = n == 3 ? cst_sub_lookup(c, w[0], w[1], w[2]) : -1;
      if (s >= 0) seen[s] = 1;
    }
  }
  for (int s = 0; s < c->nsf; s++) assert(c->sf[s].f < 0 || seen[s]);
  free(seen);
}

static int recover(struct cst *c, char *err, size_t errlen)
{
  while (c->nq > 0 || c->qinit > 0) {
    int s = c->nq > 0 ? c->queue[--c->nq] : --c->qinit;
    if (c->sf[s].f < 0) continue;
    const int *q = c->sf[s].v;
    if (cst_star_find(c, q[0], q[1], q[2]) >= 0) continue;
    c->lost_faces++;
    if (c->steiner >= c->max_steiner) {
      return tp_fail(err, errlen, TP_ERECOVER, "boundary recovery: Steiner point cap %d reached", c->max_steiner);
    }
    /* longest missing edge first */
    int best = -1;
    double bl = -1;
    for (int k = 0; k < 3; k++) {
      int a = q[k], b = q[(k + 1) % 3];
      if (cst_star_find(c, a, b, -1) >= 0) continue;
      double l = 0;
      for (int x = 0; x < 3; x++) l += (PX(a)[x] - PX(b)[x]) * (PX(a)[x] - PX(b)[x]);
      if (l > bl) {
        bl = l;
        best = k;
      }
    }
    int r;
    if (best >= 0) {
      c->lost_edges++;
      r = split_edge(c, q[best], q[(best + 1) % 3]);
    } else
      r = split_sub(c, s);
    if (r) {
      return tp_fail(err, errlen, r, "boundary recovery: %s", tp_strerror(r));
    }
    /* the split may have cut another subface (an encroached facet edge, or the edge the walk to
     * the circumcentre left the facet by) and left s itself whole and still missing: s goes back
     * on the queue, or the colouring would leak through it later */
    if (c->sf[s].f >= 0) {
      if (dt3__grow((void **)&c->queue, &c->qcap, c->nq + 1, sizeof(int))) return TP_ENOMEM;
      c->queue[c->nq++] = s;
    }
  }
  if (DT3_CHECKS) check_recovered(c);
  return 0;
}

/* the flood fill's queue is the stamp array (one entry per slot, as many as there are tets): it
 * is cleared afterwards, stamps restart */
static void colour_done(struct dt3 *d)
{
  memset(d->mark, 0, (size_t)d->nt * sizeof *d->mark);
  d->stamp = 0;
}

static int colour(struct cst *c, char *err, size_t errlen)
{
  struct dt3 *d = D;
  if (cst_grow_col(c)) return TP_ENOMEM;
  memset(c->col, -1, (size_t)d->nt);
  uint32_t *qu = d->mark;
  int n = 0;
  for (int t = 0; t < d->nt; t++)
    if (TV(t)[0] != DT3_DEAD && TV(t)[3] == DT3_INF) {
      c->col[t] = 0;
      qu[n++] = (uint32_t)t;
    }
  for (int h = 0; h < n; h++) {
    int t = (int)qu[h];
    for (int i = 0; i < 4; i++) {
      int u = TN(t)[i] >> 2;
      int sub = cst_face_is_sub(c, t, i);
      int8_t want = (int8_t)(c->col[t] ^ sub);
      if (c->col[u] < 0) {
        c->col[u] = want;
        qu[n++] = (uint32_t)u;
      } else if (c->col[u] != want) {
        colour_done(d);
        return tp_fail(err, errlen, TP_ESURFACE, "colouring: the surface does not separate space consistently "
                              "(open, overlapping or self-intersecting shells)");
      }
      if (sub && c->col[t] == 1) { /* the inside tet must lie behind the outward normal */
        const int *q = TV(t);
        int w[3], m = 0;
        for (int k = 0; k < 4; k++)
          if (k != i) w[m++] = q[k];
        int s = cst_sub_lookup(c, w[0], w[1], w[2]);
        const int *sv = c->sf[s].v;
        if (pred_orient3d(PX(sv[0]), PX(sv[1]), PX(sv[2]), PX(q[i])) > 0) {
          colour_done(d);
          return tp_fail(err, errlen, TP_ESURFACE, "colouring: surface triangles face inward");
        }
      }
    }
  }
  colour_done(d);
  return 0;
}

static void hist_inside(struct cst *c, long *h, double *mn, double *mx)
{
  struct dt3 *d = D;
  memset(h, 0, CDT_HIST_BINS * sizeof *h);
  *mn = 180;
  *mx = 0;
  for (int t = 0; t < d->nt; t++) {
    const int *q = TV(t);
    if (q[0] == DT3_DEAD || q[3] == DT3_INF || c->col[t] != 1) continue;
    double hi, lo = geom_tet_min_dihedral(PX(q[0]), PX(q[1]), PX(q[2]), PX(q[3]), &hi);
    int b = (int)(lo / 10);
    h[b < 0 ? 0 : b >= CDT_HIST_BINS ? CDT_HIST_BINS - 1 : b]++;
    if (lo < *mn) *mn = lo;
    if (hi > *mx) *mx = hi;
  }
}

/* Before the quality stage: the tets outside the region (up to the convex hull, and the
 * infinite ones) are dropped, the inside ones renumbered in slot order into the front of the
 * array, which is then shortened (its pages go back), and one ghost slot after them stands for
 * the outside (dt3.h): every face of the surface has it as its neighbour. The subfaces, the edge
 * hash and the recovery queue are freed too: from here on a face is a subface exactly when the
 * ghost is behind it (the colouring flips at every subface and only there, so inside tets meet
 * outside ones at subfaces only), and the quality stage inserts on the surface only by splitting
 * a subface in its plane (tetq.c), which needs no outside tet. */
static int drop_outside(struct cst *c)
{
  struct dt3 *d = D;
  uint32_t *map = d->mark; /* the new slot numbers (the stamps are reset afterwards) */
  int n = 0, nt = d->nt;
  for (int t = 0; t < nt; t++) {
    const int *q = TV(t);
    map[t] = q[0] != DT3_DEAD && q[3] != DT3_INF && c->col[t] == 1 ? (uint32_t)n++ : UINT32_MAX;
  }
  if (n == 0 || n >= nt) return TP_EINTERNAL; /* the infinite tets are outside: n < nt */
  if (DT3_CHECKS) /* inside meets outside only at subfaces: the ghost will stand behind each */
    for (int t = 0; t < nt; t++)
      if (map[t] != UINT32_MAX)
        for (int i = 0; i < 4; i++)
          if (map[TN(t)[i] >> 2] == UINT32_MAX) assert(cst_face_is_sub(c, t, i));
  int g = n;
  for (int t = 0; t < nt; t++) {
    if (map[t] == UINT32_MAX) continue;
    int r[8];
    memcpy(r, TV(t), sizeof r);
    for (int i = 0; i < 4; i++) {
      uint32_t u = map[r[4 + i] >> 2];
      r[4 + i] = u == UINT32_MAX ? g << 2 : (int)(u << 2) | (r[4 + i] & 3);
    }
    memcpy(TV(map[t]), r, sizeof r); /* map[t] <= t: only slots already read are written */
    c->col[map[t]] = 1;
  }
  int *G = TV(g);
  for (int k = 0; k < 4; k++) {
    G[k] = DT3_INF;
    G[4 + k] = g << 2;
  }
  c->col[g] = 0;
  memset(d->mark, 0, (size_t)nt * sizeof *d->mark);
  d->stamp = 0;
  d->nt = d->nlive = g + 1;
  d->nfree = 0;
  d->last = 0;
  d->ghost = g;
  for (int t = 0; t < g; t++)
    for (int k = 0; k < 4; k++) d->v2t[TV(t)[k]] = t;
  if (DT3_CHECKS)
    for (int t = 0; t < g; t++) dt3__check_tet(d, t);
  /* shorter arrays (shrinking keeps the contents; a failure only keeps the longer block) */
  int *tt = realloc(d->tt, (size_t)(g + 1) * 8 * sizeof *tt);
  uint32_t *mk = realloc(d->mark, (size_t)(g + 1) * sizeof *mk);
  int8_t *col = realloc(c->col, (size_t)(g + 1));
  if (tt) d->tt = tt;
  if (mk) d->mark = mk;
  if (col) c->col = col;
  if (tt && mk && col) d->tcap = c->colcap = g + 1;
  free(d->freel);
  d->freel = NULL;
  d->freecap = 0;
  free(c->sf);
  free(c->eh);
  free(c->queue);
  free(c->fl);
  c->sf = NULL;
  c->eh = NULL;
  c->queue = NULL;
  c->fl = NULL;
  c->nsf = c->sfcap = c->ehcap = c->ehn = c->nq = c->qinit = c->qcap = c->nfl = c->flcap = 0;
  return 0;
}

static int extract(struct cst *c, struct tetmesh *out)
{
  struct dt3 *d = D;
  int nt = 0;
  int *map = malloc((size_t)d->nv * sizeof *map);
  if (!map) return TP_ENOMEM;
  for (int i = 0; i < d->nv; i++) map[i] = -1;
  for (int t = 0; t < d->nt; t++) {
    const int *q = TV(t);
    if (q[0] == DT3_DEAD || q[3] == DT3_INF || c->col[t] != 1) continue;
    nt++;
    for (int k = 0; k < 4; k++) map[q[k]] = 0;
  }
  int nv = 0;
  for (int i = 0; i < d->nv; i++)
    if (map[i] == 0) map[i] = nv++;
  memset(out, 0, sizeof *out);
  out->xyz = malloc((size_t)nv * 3 * sizeof *out->xyz);
  out->tet = malloc((size_t)nt * 4 * sizeof *out->tet);
  out->region = malloc((size_t)nt * sizeof *out->region);
  out->boundary = malloc((size_t)nv);
  if (!out->xyz || !out->tet || !out->region || !out->boundary) {
    free(map);
    tetmesh_free(out);
    return TP_ENOMEM;
  }
  for (int i = 0; i < d->nv; i++)
    if (map[i] >= 0) {
      memcpy(out->xyz + 3 * (size_t)map[i], PX(i), 3 * sizeof(double));
      out->boundary[map[i]] = i < c->bndcap && c->bnd[i] ? 1 : 0;
    }
  int k = 0;
  for (int t = 0; t < d->nt; t++) {
    const int *q = TV(t);
    if (q[0] == DT3_DEAD || q[3] == DT3_INF || c->col[t] != 1) continue;
    for (int j = 0; j < 4; j++) out->tet[4 * (size_t)k + j] = map[q[j]];
    out->region[k++] = 1;
  }
  out->nv = nv;
  out->nt = nt;
  free(map);
  return 0;
}

static int uf_find(int *p, int x)
{
  while (p[x] != x) x = p[x] = p[p[x]];
  return x;
}

/* Facets: adjacent input triangles that are coplanar (to 1e-10 of their size: marching cubes'
 * flat regions, the planar quads of a parametric surface) form one facet, whose subdivision is
 * the 2D Delaunay triangulation of all its points. Kept separate, the diagonal between two
 * coplanar triangles would be a protected edge meeting the others at small angles, and the
 * encroachment splits around it would cascade. */
static int merge_facets(struct cst *c, int nt)
{
  int *p = malloc((size_t)nt * sizeof *p);
  if (!p) return TP_ENOMEM;
  for (int i = 0; i < nt; i++) p[i] = i;
  for (int h = 0; h < c->ehcap; h++) {
    const struct cst_eent *e = c->eh + h;
    if (e->s0 < 0 || e->s1 < 0) continue;
    int ea, eb;
    cst_ekey(c, e, &ea, &eb);
    const int *u = c->sf[CST_ES(e->s0)].v, *w = c->sf[CST_ES(e->s1)].v;
    int z = w[0] != ea && w[0] != eb ? w[0] : w[1] != ea && w[1] != eb ? w[1] : w[2];
    double o = pred_orient3d(PX(u[0]), PX(u[1]), PX(u[2]), PX(z)), L = 0;
    for (int k = 0; k < 3; k++) {
      double d1 = PX(u[0])[k] - PX(z)[k], d2 = PX(u[1])[k] - PX(u[2])[k];
      L += d1 * d1 + d2 * d2;
    }
    if (fabs(o) > 1e-10 * L * sqrt(L)) continue;
    int a = uf_find(p, CST_ES(e->s0)), b = uf_find(p, CST_ES(e->s1));
    if (a != b) p[a] = b;
  }
  for (int i = 0; i < nt; i++) c->sf[i].f = uf_find(p, i);
  free(p);
  return 0;
}

void cdt_opts_default(struct cdt_opts *o)
{
  o->radius_edge = 2.0;
  o->min_dihedral = 18.0;
  o->max_dihedral = 155.0;
  o->max_steiner = 0;
  o->quality = 1;
  o->sliver_refine = 0;
}

static _Thread_local int fallback_depth; /* cdt_mesh_surface re-entered for the fallback */

int cdt_mesh_surface(const struct surface *s, const struct cdt_opts *o, struct tetmesh *out,
                     struct cdt_stats *st, char *err, size_t errlen)
{
  struct cst c;
  struct cdt_stats local;
  int *ids = NULL, rc;
  memset(&c, 0, sizeof c);
  c.rng = 0x2545F4914F6CDD1Dull;
  if (!st) st = &local;
  memset(st, 0, sizeof *st);
  memset(out, 0, sizeof *out);
  if (!s || !o || s->nv < 4 || s->nt < 4 || !s->xyz || !s->tri || o->radius_edge < 0 ||
      (o->radius_edge > 0 && o->radius_edge < 1.0) || o->min_dihedral < 0 ||
      o->min_dihedral > 30 || o->max_dihedral < 120 || o->max_dihedral > 180) {
    return tp_fail(err, errlen, TP_EINVAL, "cdt: invalid surface or options (radius-edge 0 or >= 1, min dihedral "
                          "0..30, max dihedral 120..180)");
  }
  for (int i = 0; i < 3 * s->nt; i++)
    if (s->tri[i] < 0 || s->tri[i] >= s->nv) {
      return tp_fail(err, errlen, TP_ESURFACE, "cdt: triangle %d has a vertex index out of range", i / 3);
    }
  for (int i = 0; i < 3 * s->nv; i++)
    if (!isfinite(s->xyz[i])) {
      return tp_fail(err, errlen, TP_ESURFACE, "cdt: vertex %d has a non-finite coordinate", i / 3);
    }
  st->nv_input = s->nv;
  double t0 = clock_now();
  ids = malloc((size_t)s->nv * sizeof *ids);
  if (!ids) {
    rc = TP_ENOMEM;
    goto fail;
  }
  /* room for the surface points and their tets (about 6.5 per point); the arrays grow by mremap
   * past it, and their pages count in the command's peak only once touched */
  if ((rc = dt3_init(&c.d, s->nv))) goto fail;
  if ((rc = dt3_build(&c.d, s->xyz, s->nv, ids, err, errlen))) {
    if (rc == TP_EMESH) rc = TP_ESURFACE;
    goto fail;
  }
  if (c.d.nv != s->nv) {
    rc = tp_fail(err, errlen, TP_ESURFACE, "cdt: the surface has %d duplicate vertices", s->nv - c.d.nv);
    goto fail;
  }
  if ((rc = cst_grow_bnd(&c, c.d.nv))) goto fail;
  memset(c.bnd, 1, (size_t)c.d.nv);
  st->t_delaunay = clock_now() - t0;
  double t1 = clock_now();
  c.max_steiner = o->max_steiner > 0 ? o->max_steiner : 20 * s->nv + 1000;
  c.loading = 1;
  for (int i = 0; i < s->nt; i++) {
    int a = ids[s->tri[3 * i]], b = ids[s->tri[3 * i + 1]], e = ids[s->tri[3 * i + 2]];
    if (a == b || b == e || a == e) {
      rc = tp_fail(err, errlen, TP_ESURFACE, "cdt: triangle %d repeats a vertex", i);
      goto fail;
    }
    if ((rc = cst_sub_add(&c, a, b, e, i))) {
      tp_fail(err, errlen, rc, "cdt: %s at triangle %d", rc == TP_ESURFACE ? "an edge in more than "
                            "two triangles or a triangle given twice" : tp_strerror(rc), i);
      goto fail;
    }
  }
  /* input triangles are what they are: no flips among them; all of them to be checked */
  c.loading = 0;
  c.qinit = s->nt;
  free(ids);
  ids = NULL;
  if ((rc = merge_facets(&c, s->nt))) goto fail;
  c.eh_dense = 1;
  if ((rc = recover(&c, err, errlen))) goto fail;
  if ((rc = colour(&c, err, errlen))) goto fail;
  st->t_recover = clock_now() - t1;
  hist_inside(&c, st->hist_before, &st->min_dihedral, &st->max_dihedral);
  double t2 = clock_now();
  if (o->quality && (rc = drop_outside(&c))) goto fail;
  if (o->quality) {
    struct tetq_stats qs;
    if ((rc = tetq_improve(&c, o, &qs, err, errlen))) {
      if (rc == TP_ENOMEM || fallback_depth) goto fail;
      /* a safety net, not a path any input here takes: if the quality stage ever fails (the
       * Steiner cap, or its own final consistency check), mesh again without it rather than
       * fail; the caller sees quality_fallback. (The one case seen, the remeshed CT liver, was a
       * recovery bug, fixed: a subface left whole by a split was not queued again.) */
      free(ids);
      cst_free(&c);
      struct cdt_opts o2 = *o;
      o2.quality = 0;
      char why[256];
      snprintf(why, sizeof why, "%s", err);
      fallback_depth++;
      rc = cdt_mesh_surface(s, &o2, out, st, err, errlen);
      fallback_depth--;
      if (!rc) {
        st->quality_fallback = 1;
        snprintf(st->quality_error, sizeof st->quality_error, "%s", why);
      }
      return rc;
    }
    st->refined = qs.refined;
    st->slivers_flipped = qs.flipped;
    st->slivers_pulled = qs.pulled;
    st->slivers_inserted = qs.inserted;
  }
  st->t_quality = clock_now() - t2;
  hist_inside(&c, st->hist_after, &st->min_dihedral, &st->max_dihedral);
  if ((rc = extract(&c, out))) goto fail;
  st->steiner = c.steiner;
  st->steiner_surface = c.steiner_surface;
  st->lost_edges = c.lost_edges;
  st->lost_faces = c.lost_faces;
  st->nt = out->nt;
  free(ids);
  cst_free(&c);
  return 0;
fail:
  if (rc == TP_ENOMEM) tp_fail(err, errlen, rc, "cdt: out of memory");
  free(ids);
  cst_free(&c);
  return rc;
}
