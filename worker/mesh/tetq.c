/* tetq: the quality stage (the paper's step 5) on the mesher's state (cst.h).
 *
 * DESIGN. The stage works on the inside tets only: cdt.c has dropped the tets outside the surface
 * (one ghost slot stands for them, dt3.h), so a face is a subface exactly when the ghost is
 * behind it, and nothing here crosses the surface; only the last resort of (2) inserts on it.
 * (1) Delaunay refinement: inside tets whose radius-edge ratio exceeds the bound get their
 * circumcentre inserted (Bowyer-Watson in the constrained Delaunay triangulation of the region:
 * the cavity is grown from the tet holding the point and never across the surface). The point is
 * not inserted, and the tet is left to (2), when it lies outside the region as seen from the tet,
 * when it lies in the diametral ball of a surface face of its cavity (it encroaches the surface),
 * or when a boundary face of the cavity is not strictly visible from it (the cavity must be
 * star-shaped from the point for the new tets to fill it). The surface is not split here: that
 * needed the outside tets (a point on the surface has a cavity on both sides); without the
 * splits the meshes reach the same angles with a few per cent fewer tets (heart_s2, brain_s2,
 * heart, brain, liver, spleen), and the outside tets, a third of all, are not kept to the end.
 * (Step (2)'s subface split needs no outside tets: the ghost is behind each of its three faces.)
 * (2) Sliver elimination and improvement (Klingner & Shewchuk, "Aggressive tetrahedral mesh
 * improvement", 2007): every inside tet whose quality min(min dihedral, 0.75 (180 - max
 * dihedral)) is below the goal (the bars: 15 at a 15-degree or a 160-degree angle; the defaults
 * aim at 18) tries, in this order: edge removal of each of its edges (the ring of n tets around
 * an interior edge replaced by the 2n-4 tets of the best triangulation of the ring polygon,
 * Shewchuk's dynamic programme; n = 3 is the 3-2 flip, n = 4 the 4-4 flip), face removal of each
 * of its faces (the 2-3 flip); this is the paper's case (1), a sliver whose neighbours share a
 * node is reconnected away; then pulling its vertices (the paper's case (2): random trials in a
 * ball of 0.35 x the shortest incident edge, interior vertices only); then inserting a vertex:
 * below a boundary cap along the inward normal (at 0.3, 0.5 or 0.15 x its mean edge), else at the
 * centroid, in a cavity grown from the tet across the faces that are not visible from the point
 * or make its worst new tet, never across a subface or out of the region, the point then moved by
 * random trials. The tets still below the goal then get four passes more with more candidates
 * (insert_at's more), and there, when nothing above fixes a tet, a subface split (split_sub: a
 * point in the plane of one of its subfaces, for a sharp surface edge that needs one tet) and a
 * ring insertion (ring_insert: a point in the wedge of its worst surface edge). Each operation is
 * applied only when the worst tet it creates is better than the worst tet it removes, and only to
 * inside tets, never across a subface or around a surface edge: the boundary stays the recovered
 * surface (the input surface, subdivided; split_sub's point lies on a subface), the volume the same.
 * The validity of a replacement is exact: every new tet positively oriented by orient3d, with the
 * new tets forming a consistently oriented complex on the old cavity's boundary (edge removal:
 * each triangle of the ring taken in the ring's own turning sense; then the degree of the map is
 * one, no overlap), and a final check of every inside face (neighbours symmetric, apexes on
 * opposite sides) before the mesh is handed out. Passes repeat while they make progress. After (2)
 * the mesh is no longer Delaunay, which nothing downstream needs.
 * (3) A flat tet of four coplanar surface points with two boundary faces is dropped (its planar
 * quad's other diagonal becomes the boundary). */
#include "tetq.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cdt.h"
#include "cst.h"
#include "geom.h"
#include "pred.h"
#include "tp_err.h"

#define PX(v) (c->d.xyz + 3 * (size_t)(v))

static double qdeg(const double *a, const double *b, const double *e, const double *f);
static int local_check(struct cst *c);

struct qent { int t, v[4]; };

static int is_bad(struct cst *c, int t, const struct cdt_opts *o)
{
  const int *q = c->d.tt + 8 * (size_t)t;
  const double *a = PX(q[0]), *b = PX(q[1]), *e = PX(q[2]), *f = PX(q[3]);
  if (o->radius_edge > 0 && geom_tet_radius_edge(a, b, e, f) > o->radius_edge) return 1;
  if (o->sliver_refine <= 0) return 0; /* angles are the improvement stage's (no acos here) */
  double mx, mn = geom_tet_min_dihedral(a, b, e, f, &mx);
  return mn < o->min_dihedral || mx > o->max_dihedral ? 2 : 0;
}

static int push_q(struct qent **qq, int *n, int *cap, struct cst *c, int t)
{
  if (dt3__grow((void **)qq, cap, *n + 1, sizeof **qq)) return TP_ENOMEM;
  struct qent *e = *qq + (*n)++;
  e->t = t;
  memcpy(e->v, c->d.tt + 8 * (size_t)t, 4 * sizeof(int));
  return 0;
}

/* clears the work list for slots 0..nt-1 (a pass's start); 0 or TP_ENOMEM */
static int qbit_reset(struct cst *c, int nt)
{
  int nbytes = (nt + 7) / 8;
  if (dt3__grow((void **)&c->qbit, &c->qbitcap, nbytes, 1)) return TP_ENOMEM;
  memset(c->qbit, 0, (size_t)nbytes);
  c->qbits = nt;
  return 0;
}
static inline void qbit_set(struct cst *c, int t) { c->qbit[t >> 3] |= (uint8_t)(1u << (t & 7)); }
static inline int qbit_get(const struct cst *c, int t) { return c->qbit[t >> 3] >> (t & 7) & 1; }

/* uniform in [-1, 1) */
static double urand(uint64_t *r) { return dt3_unit(r) * 2 - 1; }

static double d2(const double *a, const double *b)
{
  double x = a[0] - b[0], y = a[1] - b[1], z = a[2] - b[2];
  return x * x + y * y + z * z;
}

/* One circumcentre insertion for bad tet t, inside the region (the outside is dt3's ghost slot
 * here: cdt.c drops the outside tets before this stage): the cavity of the tets whose
 * circumsphere holds the point, grown from the tet that contains it and never across the
 * surface, is replaced by the tets joining the point to its boundary. The point is not inserted
 * (the tet is left to the improvement stage) when it lies outside the region as seen from t,
 * when a surface face on the cavity's boundary is not strictly visible from it, or when it lies
 * in such a face's diametral ball (it encroaches the surface: points that near the boundary only
 * make slivers against it). Returns 1 inserted, 0 not, <0 error. */
static int refine_one(struct cst *c, int t, struct qent **qq, int *nq, int *qcap,
                      const struct cdt_opts *o)
{
  struct dt3 *d = &c->d;
  const int *q = TV(t);
  double cc[3];
  if (geom_tet_circumcentre(PX(q[0]), PX(q[1]), PX(q[2]), PX(q[3]), cc)) return 0;
  int v = dt3_push_vertex(d, cc);
  if (v < 0) return v;
  int s0 = dt3_locate(d, cc, t);
  if (s0 == d->ghost || c->col[s0] != 1) {
    dt3_pop_vertex(d);
    return 0;
  }
  int r = dt3_cavity(d, v, s0);
  if (r) {
    dt3_pop_vertex(d);
    return r > 0 ? 0 : r;
  }
  for (int j = 0; j < d->nbnd; j++) {
    const struct dt3_bface *f = d->bf + j;
    const double *a = PX(f->v[0]), *b = PX(f->v[1]), *e = PX(f->v[2]);
    /* every boundary face strictly visible: the cavity is star-shaped from the point, so the
     * new tets fill it exactly (a cavity grown around the end of a surface edge need not be) */
    if (pred_orient3d(PX(v), a, b, e) <= 0) {
      dt3_pop_vertex(d);
      return 0;
    }
    double fc[3];
    if (f->out >> 2 == d->ghost && (geom_tri_circumcentre(a, b, e, fc) || d2(PX(v), fc) < d2(a, fc))) {
      dt3_pop_vertex(d);
      return 0;
    }
  }
  for (int h = 0; h < d->ncav; h++) cst_unqueue(c, d->cav[h]);
  if ((r = dt3_commit(d, v))) return r;
  if (v >= c->bndcap) {
    int old = c->bndcap;
    if (dt3__grow((void **)&c->bnd, &c->bndcap, v + 1, 1)) return TP_ENOMEM;
    memset(c->bnd + old, 0, (size_t)(c->bndcap - old));
  }
  c->bnd[v] = 0;
  if (cst_grow_col(c)) return TP_ENOMEM;
  int nb = d->nbnd;
  for (int j = 0; j < nb; j++) {
    int s = d->bnd[j];
    c->col[s] = 1;
    for (int k = 1; k < 4; k++) d->v2t[TV(s)[k]] = s; /* fresh hints: the walks stay inside */
  }
  c->steiner++;
  for (int j = 0; j < nb; j++) {
    int s = d->bnd[j];
    int why = is_bad(c, s, o);
    if ((why == 1 || (why == 2 && o->sliver_refine > 0)) && push_q(qq, nq, qcap, c, s))
      return TP_ENOMEM;
  }
  return 1;
}

/* the worst quality (qdeg) over the star (n tets in c->tmp), -2000 if one is not positive */
static double star_q(struct cst *c, int n, int exact)
{
  double w = 1000;
  for (int h = 0; h < n; h++) {
    const int *q = c->d.tt + 8 * (size_t)c->tmp[h];
    if (q[3] < 0) return -1000;
    const double *a = PX(q[0]), *b = PX(q[1]), *e = PX(q[2]), *f = PX(q[3]);
    if (exact ? pred_orient3d(a, b, e, f) <= 0 : geom_tet_volume(a, b, e, f) <= 0) return -2000;
    double x = qdeg(a, b, e, f);
    if (x < w) w = x;
  }
  return w;
}

/* case (b): pull vertex v; 1 when moved to a better position */
static int pull(struct cst *c, int v, uint64_t *rng)
{
  int kind = v < c->bndcap ? c->bnd[v] : 0;
  if (kind == 1) return 0; /* input vertices never move */
  int n = cst_star(c, v);
  if (n <= 0) return 0;
  for (int h = 0; h < n; h++)
    if (c->col[c->tmp[h]] != 1 || c->d.tt[8 * (size_t)c->tmp[h] + 3] < 0) return 0;
  double q0 = star_q(c, n, 0), best = q0, p0[3], pb[3], lmin = HUGE_VAL;
  memcpy(p0, PX(v), sizeof p0);
  memcpy(pb, p0, sizeof pb);
  for (int h = 0; h < n; h++) {
    const int *q = c->d.tt + 8 * (size_t)c->tmp[h];
    for (int k = 0; k < 4; k++) {
      if (q[k] == v) continue;
      double l = 0;
      for (int x = 0; x < 3; x++) l += (PX(q[k])[x] - p0[x]) * (PX(q[k])[x] - p0[x]);
      if (l < lmin) lmin = l;
    }
  }
  double rad = 0.35 * sqrt(lmin);
  const double *con = kind >= 2 ? cst_con(c, v) : NULL;
  if (kind >= 2 && !con) return 0;
  for (int trial = 0; trial < 12; trial++) {
    double dlt[3];
    for (int k = 0; k < 3; k++) {
      dlt[k] = urand(rng) * rad * (trial < 6 ? 1 : 0.3);
    }
    if (kind == 2) { /* along the edge */
      double t = dlt[0] * con[0] + dlt[1] * con[1] + dlt[2] * con[2];
      for (int k = 0; k < 3; k++) dlt[k] = t * con[k];
    } else if (kind == 3) { /* in the facet plane */
      double t = dlt[0] * con[0] + dlt[1] * con[1] + dlt[2] * con[2];
      for (int k = 0; k < 3; k++) dlt[k] -= t * con[k];
    }
    for (int k = 0; k < 3; k++) PX(v)[k] = p0[k] + dlt[k];
    double qq = star_q(c, n, 0);
    if (qq > best && star_q(c, n, 1) > -2000) {
      best = qq;
      memcpy(pb, PX(v), sizeof pb);
    }
  }
  memcpy(PX(v), pb, sizeof pb);
  if (DT3_CHECKS && best > q0) /* the moved vertex's star still positive */
    for (int h = 0; h < n; h++) dt3__check_tet(&c->d, c->tmp[h]);
  return best > q0;
}

/* Case (a) on the boundary: a flat tet (four coplanar surface points, as the two triangles of a
 * planar cocircular quad give) with two or more faces on the boundary is a local reconnection of
 * the boundary away: dropping it swaps the quad's diagonal, the boundary covers the same plane
 * region and the volume does not change (below 1e-12 of the tet's edge cube). */
static int drop_flat(struct cst *c)
{
  struct dt3 *d = &c->d;
  int n = 0;
  for (int t = 0; t < d->nt; t++) {
    const int *q = TV(t);
    if (q[0] == DT3_DEAD || q[3] == DT3_INF || c->col[t] != 1) continue;
    int out = 0;
    for (int i = 0; i < 4; i++) out += c->col[TN(t)[i] >> 2] != 1;
    if (out < 2) continue;
    const double *p[4] = {PX(q[0]), PX(q[1]), PX(q[2]), PX(q[3])};
    double L = 0;
    for (int i = 0; i < 4; i++)
      for (int j = i + 1; j < 4; j++) {
        double l = 0;
        for (int k = 0; k < 3; k++) l += (p[i][k] - p[j][k]) * (p[i][k] - p[j][k]);
        if (l > L) L = l;
      }
    L = sqrt(L);
    if (geom_tet_volume(p[0], p[1], p[2], p[3]) > 1e-12 * L * L * L) continue;
    c->col[t] = 0;
    n++;
  }
  return n;
}

/* ---- (3) topological and geometric improvement (Klingner & Shewchuk, "Aggressive tetrahedral
 * mesh improvement", 2007; Shewchuk, "Two discrete optimization algorithms for the topological
 * improvement of tetrahedral meshes", 2002): edge removal (3-2, 4-4 and the general n -> 2n-4
 * by dynamic programming over the edge's ring), face removal (2-3), vertex smoothing and vertex
 * insertion, each applied only when the worst quality of the tets it replaces improves. All of
 * them act on inside tets only and never on a subface or a surface edge, so the boundary stays
 * the recovered surface; the mesh is no longer Delaunay afterwards. ---- */

/* quality in degrees, min(min dihedral, 0.75 (180 - max dihedral)): 15 at a 15-degree or a
 * 160-degree angle, the project's two bars; orientation-blind (callers check the sign) */
static double qdeg(const double *a, const double *b, const double *e, const double *f)
{
  const double *p[4] = {a, b, e, f};
  static const int fc[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
  double n[4][3];
  for (int i = 0; i < 4; i++) {
    const double *x = p[fc[i][0]], *y = p[fc[i][1]], *z = p[fc[i][2]];
    double u[3] = {y[0] - x[0], y[1] - x[1], y[2] - x[2]}, w[3] = {z[0] - x[0], z[1] - x[1], z[2] - x[2]};
    n[i][0] = u[1] * w[2] - u[2] * w[1];
    n[i][1] = u[2] * w[0] - u[0] * w[2];
    n[i][2] = u[0] * w[1] - u[1] * w[0];
    double l = sqrt(n[i][0] * n[i][0] + n[i][1] * n[i][1] + n[i][2] * n[i][2]);
    if (!(l > 0)) return -90;
    n[i][0] /= l;
    n[i][1] /= l;
    n[i][2] /= l;
  }
  double cmax = -1, cmin = 1;
  for (int i = 0; i < 4; i++)
    for (int j = i + 1; j < 4; j++) {
      double cs = -(n[i][0] * n[j][0] + n[i][1] * n[j][1] + n[i][2] * n[j][2]);
      if (cs > cmax) cmax = cs;
      if (cs < cmin) cmin = cs;
    }
  if (cmax > 1) cmax = 1;
  if (cmin < -1) cmin = -1;
  double lo = acos(cmax) * (180.0 / M_PI), hi = acos(cmin) * (180.0 / M_PI);
  double x = 0.75 * (180.0 - hi);
  return lo < x ? lo : x;
}

static double qtet(const struct cst *c, int t)
{
  const int *q = c->d.tt + 8 * (size_t)t;
  return qdeg(PX(q[0]), PX(q[1]), PX(q[2]), PX(q[3]));
}

static int inside_tet(const struct cst *c, int t)
{
  const int *q = c->d.tt + 8 * (size_t)t;
  return q[0] != DT3_DEAD && q[3] != DT3_INF && c->col[t] == 1;
}

/* a free tet slot (the free list first, else a new one: dt3_reserve grows the records and their
 * zeroed stamps by dt3's own rule, then the colour array follows). */
static int new_slot(struct cst *c)
{
  struct dt3 *d = &c->d;
  if (d->nfree) return d->freel[--d->nfree];
  if (d->nt == d->tcap) {
    if (dt3_reserve(d, d->nt + 1)) return TP_ENOMEM;
    if (cst_grow_col(c)) return TP_ENOMEM;
  }
  return d->nt++;
}

#define RMAX 96 /* tets in one local replacement, at most */

static void key3(const int *q, int i, int *k)
{
  int n = 0;
  for (int j = 0; j < 4; j++)
    if (j != i) k[n++] = q[j];
  int t;
  if (k[0] > k[1]) { t = k[0]; k[0] = k[1]; k[1] = t; }
  if (k[1] > k[2]) { t = k[1]; k[1] = k[2]; k[2] = t; }
  if (k[0] > k[1]) { t = k[0]; k[0] = k[1]; k[1] = t; }
}

/* Replaces the inside tets cav[0..nc) by the positively oriented tets nw[0..nn) that fill the
 * same region: every face of a new tet is either a face of another new tet or a boundary face of
 * the cavity, and every boundary face is used once. Returns 0 (done), 1 (the faces do not match:
 * nothing changed) or TP_ENOMEM. */
static int replace_split(struct cst *c, const int *cav, int nc, int (*nw)[4], int nn, int skip, int sv);
static int replace(struct cst *c, const int *cav, int nc, int (*nw)[4], int nn)
{
  return replace_split(c, cav, nc, nw, nn, -1, -1);
}

/* replace, with the cavity's subface skip (tet << 2 | face, -1 none) split at the new vertex sv
 * on it: skip is no boundary face to match, and the three new faces on it (the new faces that
 * hold sv and match nothing) get the ghost behind them, new subfaces */
#define LSUB (-(1 << 29))
static int replace_split(struct cst *c, const int *cav, int nc, int (*nw)[4], int nn, int skip, int sv)
{
  struct dt3 *d = &c->d;
  if (nc > RMAX || nn > RMAX) return 1;
  int nsub = 0;
  int bk[4 * RMAX][3], bcode[4 * RMAX], bused[4 * RMAX], nb = 0;
  for (int h = 0; h < nc; h++) {
    int t = cav[h];
    for (int i = 0; i < 4; i++) {
      int u = TN(t)[i] >> 2, inc = 0;
      for (int g = 0; g < nc && !inc; g++) inc = cav[g] == u;
      if (inc || (t << 2 | i) == skip) continue;
      key3(TV(t), i, bk[nb]);
      bcode[nb] = TN(t)[i];
      bused[nb++] = 0;
    }
  }
  int nk[RMAX][4][3], link[RMAX][4]; /* link: >= 0 new tet k*4+i, or -1 - boundary face b */
  for (int k = 0; k < nn; k++)
    for (int i = 0; i < 4; i++) {
      key3(nw[k], i, nk[k][i]);
      link[k][i] = -(1 << 30);
    }
  for (int k = 0; k < nn; k++)
    for (int i = 0; i < 4; i++) {
      if (link[k][i] != -(1 << 30)) continue;
      const int *x = nk[k][i];
      int found = 0;
      for (int k2 = k + 1; k2 < nn && !found; k2++)
        for (int i2 = 0; i2 < 4; i2++) {
          const int *y = nk[k2][i2];
          if (x[0] == y[0] && x[1] == y[1] && x[2] == y[2]) {
            if (link[k2][i2] != -(1 << 30)) return 1;
            link[k][i] = 4 * k2 + i2;
            link[k2][i2] = 4 * k + i;
            found = 1;
            break;
          }
        }
      for (int b = 0; b < nb && !found; b++) {
        const int *y = bk[b];
        if (x[0] == y[0] && x[1] == y[1] && x[2] == y[2]) {
          if (bused[b]) return 1;
          bused[b] = 1;
          link[k][i] = -1 - b;
          found = 1;
        }
      }
      if (!found && sv >= 0 && (x[0] == sv || x[1] == sv || x[2] == sv)) {
        link[k][i] = LSUB;
        nsub++;
        found = 1;
      }
      if (!found) return 1;
    }
  for (int b = 0; b < nb; b++)
    if (!bused[b]) return 1;
  if (sv >= 0 && nsub != 3) return 1;
  for (int h = 0; h < nc; h++) cst_unqueue(c, cav[h]);
  int sl[RMAX];
  sl[0] = d->last;  /* kept if nothing were made (nn is at least 1: the compiler cannot tell) */
  for (int k = 0; k < nn; k++) {
    if (k < nc) sl[k] = cav[k];
    else if ((sl[k] = new_slot(c)) < 0) return TP_ENOMEM;
  }
  if (nc > nn) {
    if (dt3__grow((void **)&d->freel, &d->freecap, d->nfree + nc - nn, sizeof(int))) return TP_ENOMEM;
    for (int h = nn; h < nc; h++) {
      TV(cav[h])[0] = DT3_DEAD;
      c->col[cav[h]] = 0;
      d->freel[d->nfree++] = cav[h];
    }
  }
  for (int k = 0; k < nn; k++) {
    int s = sl[k];
    memcpy(TV(s), nw[k], 4 * sizeof(int));
    for (int i = 0; i < 4; i++) {
      int l = link[k][i];
      if (l >= 0) TN(s)[i] = (sl[l >> 2] << 2) | (l & 3);
      else if (l == LSUB) TN(s)[i] = d->ghost << 2;
      else {
        int code = bcode[-1 - l];
        TN(s)[i] = code;
        TN(code >> 2)[code & 3] = (s << 2) | i;
      }
      d->v2t[nw[k][i]] = s;
    }
    c->col[s] = 1;
  }
  d->nlive += nn - nc;
  d->last = sl[0];
  if (DT3_CHECKS) /* the new tets positive, glued both ways; the cavity's boundary faces (the
                     surface's among them) each a face of one new tet */
    for (int k = 0; k < nn; k++) dt3__check_tet(d, sl[k]);
  return 0;
}

static double orient(const struct cst *c, const int *q)
{
  return pred_orient3d(PX(q[0]), PX(q[1]), PX(q[2]), PX(q[3]));
}

/* an oriented copy of (a, b, e, f): swapped to be positive; 0 when flat */
static int orient_tet(const struct cst *c, int a, int b, int e, int f, int *out)
{
  int q[4] = {a, b, e, f};
  double o = orient(c, q);
  if (o == 0) return 0;
  if (o < 0) {
    q[0] = b;
    q[1] = a;
  }
  memcpy(out, q, sizeof q);
  return 1;
}

/* edge removal of edge (a, b) of inside tet t: the ring of tets around it replaced by the best
 * triangulation of its link polygon joined to a and b (Shewchuk's dynamic programme). 1 done,
 * 0 not possible or no better, <0 error. */
#define EMAX 9
static int edge_remove(struct cst *c, int t, int a, int b)
{
  struct dt3 *d = &c->d;
  int ring[EMAX + 1], tets[EMAX + 1], n = 0, x = -1, y = -1;
  for (int k = 0; k < 4; k++) {
    int w = TV(t)[k];
    if (w == a || w == b) continue;
    if (x < 0) x = w;
    else y = w;
  }
  int cur = t, from = x, to = y;
  double qold = 90;
  for (;;) {
    if (n == EMAX || !inside_tet(c, cur)) return 0;
    ring[n] = from;
    tets[n++] = cur;
    double q = qtet(c, cur);
    if (q < qold) qold = q;
    int i = TV(cur)[0] == from ? 0 : TV(cur)[1] == from ? 1 : TV(cur)[2] == from ? 2 : 3;
    if (cst_face_is_sub(c, cur, i)) return 0; /* the face (a, b, to) is a subface */
    int nx = TN(cur)[i] >> 2, z = -1;
    for (int k = 0; k < 4; k++) {
      int w = TV(nx)[k];
      if (w != a && w != b && w != to) z = w;
    }
    if (z < 0) return 0;
    from = to;
    to = z;
    cur = nx;
    if (cur == t) break;
  }
  if (n < 3) return 0;
  double s0 = pred_orient3d(PX(a), PX(b), PX(ring[0]), PX(ring[1]));
  if (s0 == 0) return 0;
  /* tri[i][j][k] quality of the triangle (ring i, j, k) joined to a and b */
  static _Thread_local double tq[EMAX][EMAX][EMAX];
  for (int i = 0; i < n; i++)
    for (int j = i + 1; j < n; j++)
      for (int k = j + 1; k < n; k++) {
        const double *pa = PX(a), *pb = PX(b), *pi = PX(ring[i]), *pj = PX(ring[j]), *pk = PX(ring[k]);
        double oa = pred_orient3d(pa, pi, pj, pk), ob = pred_orient3d(pb, pi, pj, pk);
        double q = -100;
        /* a and b on the two sides of the triangle, and on the sides the ring's turning sense
         * gives (s0): with the polygon triangulated consistently, then the new tets are a
         * positively oriented complex with the old boundary, a valid replacement; the sides
         * alone are not enough (a triangle taken the other way round overlaps the outside) */
        if ((s0 > 0 && oa > 0 && ob < 0) || (s0 < 0 && oa < 0 && ob > 0)) {
          double q1 = qdeg(pa, pi, pj, pk), q2 = qdeg(pb, pi, pj, pk);
          q = q1 < q2 ? q1 : q2;
        }
        tq[i][j][k] = q;
      }
  double best[EMAX][EMAX];
  int arg[EMAX][EMAX];
  for (int i = 0; i + 1 < n; i++) best[i][i + 1] = 1000;
  for (int len = 2; len < n; len++)
    for (int i = 0; i + len < n; i++) {
      int j = i + len;
      best[i][j] = -1000;
      arg[i][j] = -1;
      for (int k = i + 1; k < j; k++) {
        double q = tq[i][k][j];
        if (best[i][k] < q) q = best[i][k];
        if (best[k][j] < q) q = best[k][j];
        if (q > best[i][j]) {
          best[i][j] = q;
          arg[i][j] = k;
        }
      }
    }
  if (best[0][n - 1] <= qold + 1e-3) return 0;
  int nw[2 * EMAX][4], nn = 0, st[EMAX][2], ns = 0;
  st[ns][0] = 0;
  st[ns++][1] = n - 1;
  while (ns) {
    int i = st[--ns][0], j = st[ns][1];
    if (j - i < 2) continue;
    int k = arg[i][j];
    if (!orient_tet(c, a, ring[i], ring[k], ring[j], nw[nn]) ||
        !orient_tet(c, b, ring[i], ring[k], ring[j], nw[nn + 1]))
      return 0;
    nn += 2;
    st[ns][0] = i;
    st[ns++][1] = k;
    st[ns][0] = k;
    st[ns++][1] = j;
  }
  int r = replace(c, tets, n, nw, nn);
  return r < 0 ? r : r == 0;
}

/* face removal (2-3 flip) of face i of inside tet t: 1 done, 0 not possible or no better */
static int flip23(struct cst *c, int t, int i)
{
  struct dt3 *d = &c->d;
  int u = TN(t)[i] >> 2;
  if (!inside_tet(c, u) || cst_face_is_sub(c, t, i)) return 0;
  int a = TV(t)[i], e = -1, f[3], m = 0;
  for (int k = 0; k < 4; k++)
    if (k != i) f[m++] = TV(t)[k];
  for (int k = 0; k < 4; k++) {
    int w = TV(u)[k];
    if (w != f[0] && w != f[1] && w != f[2]) e = w;
  }
  double q0 = qtet(c, t), q1 = qtet(c, u), qold = q0 < q1 ? q0 : q1, qnew = 90;
  int nw[3][4], q0r[4] = {f[0], f[1], a, e};
  if (orient(c, q0r) < 0) {
    int w = f[0];
    f[0] = f[1];
    f[1] = w;
  }
  for (int k = 0; k < 3; k++) {
    /* (f_k, f_k+1, a, e): the new tets around edge a-e; all positive exactly when a-e crosses
     * the face's interior (the union of the two tets is convex there) */
    int q[4] = {f[k], f[(k + 1) % 3], a, e};
    if (orient(c, q) <= 0) return 0;
    memcpy(nw[k], q, sizeof q);
    double x = qdeg(PX(q[0]), PX(q[1]), PX(q[2]), PX(q[3]));
    if (x < qnew) qnew = x;
  }
  if (qnew <= qold + 1e-3) return 0;
  int cav[2] = {t, u};
  int r = replace(c, cav, 2, nw, 3);
  return r < 0 ? r : r == 0;
}


/* the inward unit normal of the subfaces of tet t (their mean), 0 when t has none */
static int inward_normal(struct cst *c, int t, double *nin)
{
  const int *q = c->d.tt + 8 * (size_t)t;
  int ns = 0;
  nin[0] = nin[1] = nin[2] = 0;
  for (int i = 0; i < 4; i++) {
    if (!cst_face_is_sub(c, t, i)) continue;
    int x[3], m = 0;
    for (int k = 0; k < 4; k++)
      if (k != i) x[m++] = q[k];
    double u[3], w[3];
    for (int k = 0; k < 3; k++) {
      u[k] = PX(x[1])[k] - PX(x[0])[k];
      w[k] = PX(x[2])[k] - PX(x[0])[k];
    }
    double cr[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
    double sg = 0;
    for (int k = 0; k < 3; k++) sg += cr[k] * (PX(q[i])[k] - PX(x[0])[k]);
    double l = sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]);
    if (!(l > 0)) continue;
    for (int k = 0; k < 3; k++) nin[k] += (sg > 0 ? cr[k] : -cr[k]) / l;
    ns++;
  }
  double l = sqrt(nin[0] * nin[0] + nin[1] * nin[1] + nin[2] * nin[2]);
  if (!ns || !(l > 0)) return 0;
  for (int k = 0; k < 3; k++) nin[k] /= l;
  return 1;
}

/* a star-shaped cavity for a new point: its tets and boundary faces (tet << 2 | face) */
struct icav { int t[RMAX], nt, f[4 * RMAX], nf, skip; }; /* skip: a subface left out (split_sub) */

static int icav_has(const struct icav *k, int t)
{
  for (int h = 0; h < k->nt; h++)
    if (k->t[h] == t) return 1;
  return 0;
}
static void icav_faces(const struct cst *c, struct icav *k)
{
  k->nf = 0;
  for (int h = 0; h < k->nt; h++) {
    int t = k->t[h];
    for (int i = 0; i < 4; i++)
      if ((t << 2 | i) != k->skip && !icav_has(k, c->d.tt[8 * (size_t)t + 4 + i] >> 2))
        k->f[k->nf++] = t << 2 | i;
  }
}

/* Inserts interior point p (a Steiner point, bnd 0) with cavity k: its tets replaced by the new
 * point joined to k's faces. 1 done, 0 not (a cavity past RMAX faces, or replace refusing it),
 * <0 error. */
static int insert_cavity(struct cst *c, const double p[3], const struct icav *k)
{
  struct dt3 *d = &c->d;
  static _Thread_local int nw[4 * RMAX][4];
  if (k->nf > RMAX) return 0;
  int v = dt3_push_vertex(d, p);
  if (v < 0) return v;
  if (cst_grow_bnd(c, v + 1)) return TP_ENOMEM;
  c->bnd[v] = 0;
  for (int h = 0; h < k->nf; h++) {
    int ft = k->f[h] >> 2, fi = k->f[h] & 3;
    memcpy(nw[h], TV(ft), 4 * sizeof(int));
    nw[h][fi] = v;
  }
  int r = replace(c, k->t, k->nt, nw, k->nf);
  if (r) {
    dt3_pop_vertex(d);
    return r < 0 ? r : 0;
  }
  c->steiner++;
  return 1;
}
/* the worst quality of the tets joining p to the cavity's boundary faces; -200 when one is not
 * positive (exact), and *worst gets that face */
static double icav_q(const struct cst *c, const struct icav *k, const double *p, int exact, int *worst)
{
  double w = 1000;
  *worst = -1;
  for (int h = 0; h < k->nf; h++) {
    int t = k->f[h] >> 2, i = k->f[h] & 3;
    const int *q = c->d.tt + 8 * (size_t)t;
    const double *x[4] = {PX(q[0]), PX(q[1]), PX(q[2]), PX(q[3])};
    x[i] = p;
    double o = exact ? pred_orient3d(x[0], x[1], x[2], x[3]) : geom_tet_volume(x[0], x[1], x[2], x[3]);
    if (o <= 0) {
      *worst = k->f[h];
      return -200;
    }
    double qq = qdeg(x[0], x[1], x[2], x[3]);
    if (qq < w) {
      w = qq;
      *worst = k->f[h];
    }
  }
  return w;
}

/* Moves point bp (quality bestq with cavity k) by up to `trials` random trials in a ball of radius
 * rad (halved on every sixth trial that gains nothing), until its cavity's worst new tet reaches goal;
 * then inserts it (insert_cavity) when that beats the cavity's worst tet now. 1 done, 0 not, <0
 * error. */
static int move_insert(struct cst *c, struct icav *k, double bp[3], double bestq, double rad, int trials,
                       double goal, uint64_t *rng)
{
  double qold = 90;
  for (int h = 0; h < k->nt; h++) {
    double x = qtet(c, k->t[h]);
    if (x < qold) qold = x;
  }
  for (int trial = 0; trial < trials && bestq < goal; trial++) {
    double x[3];
    for (int j = 0; j < 3; j++) x[j] = bp[j] + rad * urand(rng);
    int wf;
    double v = icav_q(c, k, x, 0, &wf);
    if (v > bestq && icav_q(c, k, x, 1, &wf) > -200) {
      bestq = v;
      memcpy(bp, x, 3 * sizeof *bp);
    } else if (trial % 6 == 5)
      rad *= 0.5;
  }
  if (bestq <= qold + 1e-3) return 0;
  return insert_cavity(c, bp, k);
}

/* the cavity for point p grown from t (across the faces that are not visible from p or give
 * its worst new tet, never across a subface or out of the region), its best state kept in
 * *bestq, *bestc, bp when it beats *bestq; t < 0: grown from the tets in cv */
static void grow_cavity(struct cst *c, int t, const double *p, double goal, struct icav *cv, double *bestq,
                        struct icav *bestc, double *bp)
{
  struct dt3 *d = &c->d;
  if (t >= 0) {
    cv->nt = 1;
    cv->t[0] = t;
  }
  for (int grow = 0; grow < 24; grow++) {
    icav_faces(c, cv);
    int wf;
    double x = icav_q(c, cv, p, 0, &wf);
    if (x > *bestq && x > -200 && icav_q(c, cv, p, 1, &wf) > -200) {
      *bestq = x;
      *bestc = *cv;
      memcpy(bp, p, 3 * sizeof *bp);
    }
    if (x >= goal || wf < 0) break;
    int wt = wf >> 2, wi = wf & 3, u = TN(wt)[wi] >> 2;
    if (!inside_tet(c, u) || cst_face_is_sub(c, wt, wi) || cv->nt >= 40) break;
    cv->t[cv->nt++] = u;
  }
}

/* vertex insertion for bad tet t: candidate points (inside a boundary cap, below it along the
 * inward normal; else the centroid; with more, also deeper and shallower below the cap, the
 * edge midpoints and the face centroids), a cavity grown from t (grow_cavity), the point then
 * moved (random trials) to improve the worst new tet. Committed only when that beats the worst
 * tet of the cavity. 1 done, 0 not, <0 error. */
static int insert_at(struct cst *c, int t, double goal, uint64_t *rng, int more)
{
  struct dt3 *d = &c->d;
  const int *q = TV(t);
  double cen[3] = {0, 0, 0}, L = 0, nin[3];
  for (int i = 0; i < 4; i++) {
    for (int k = 0; k < 3; k++) cen[k] += 0.25 * PX(q[i])[k];
    for (int j = i + 1; j < 4; j++) L += sqrt(d2(PX(q[i]), PX(q[j]))) / 6;
  }
  int cap = inward_normal(c, t, nin);
  static _Thread_local struct icav cv, bestc;
  static const double depth[8] = {0.3, 0.5, 0.15, 0.05, 0.1, 0.2, 0.4, 0.7};
  static const int ed[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  double bestq = -1000, bp[3];
  int ncand = cap ? 3 : 1;
  if (more) ncand = (cap ? 8 : 1) + 10;
  cv.skip = -1;
  for (int cd = 0; cd < ncand; cd++) {
    double p[3];
    int ncap = cap ? (more ? 8 : 3) : 1;
    if (cd < ncap)
      for (int k = 0; k < 3; k++) p[k] = cen[k] + (cap ? depth[cd] * L * nin[k] : 0);
    else {
      int e = cd - ncap;
      for (int k = 0; k < 3; k++) /* just inside the tet: on its edge or face a new tet is flat */
        p[k] = 0.1 * cen[k] + 0.9 * (e < 6 ? 0.5 * (PX(q[ed[e][0]])[k] + PX(q[ed[e][1]])[k])
                                           : (4 * cen[k] - PX(q[e - 6])[k]) / 3);
    }
    grow_cavity(c, t, p, goal, &cv, &bestq, &bestc, bp);
  }
  if (bestq <= -200) return 0;
  return move_insert(c, &bestc, bp, bestq, 0.25 * L, more ? 96 : 24, goal, rng);
}


/* Ring insertion for bad tet t whose smallest dihedral angle is at a surface edge e: the tets
 * around e (between its two subfaces) share the region's angle there, and one of them is thin
 * when the ring's vertices are all on the surface (a thin part of the region), where neither a
 * flip (e is on the surface) nor moving a vertex helps. A point in the wedge, on its bisector at
 * a few distances from e's midpoint (0.2 to 0.9 x |e|), with the ring as the cavity (then grown
 * as grow_cavity does) makes the two tets on e's subfaces share the angle evenly; the point is
 * then moved by random trials. Committed only when the worst new tet beats the worst tet of the
 * cavity. 1 done, 0 not, <0 error. */
static int ring_insert(struct cst *c, int t, double goal, uint64_t *rng)
{
  struct dt3 *d = &c->d;
  static _Thread_local struct icav cv, bestc;
  static const int ed[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  const int *q = TV(t);
  /* the edge of the smallest dihedral angle: the faces opposite its two other vertices */
  double amin = 1000;
  int ea = -1, eb = -1, ex = -1, ey = -1;
  for (int k = 0; k < 6; k++) {
    int i = ed[k][0], j = ed[k][1], x = -1, y = -1;
    for (int g = 0; g < 4; g++)
      if (g != i && g != j) {
        if (x < 0) x = g;
        else y = g;
      }
    const double *pi = PX(q[i]), *pj = PX(q[j]), *px = PX(q[x]), *py = PX(q[y]);
    double e[3], u[3], w[3], le = 0, cu = 0, cw = 0, uw = 0;
    for (int g = 0; g < 3; g++) {
      e[g] = pj[g] - pi[g];
      le += e[g] * e[g];
    }
    for (int g = 0; g < 3; g++) {
      u[g] = px[g] - pi[g];
      w[g] = py[g] - pi[g];
    }
    double eu = (u[0] * e[0] + u[1] * e[1] + u[2] * e[2]) / le, ew = (w[0] * e[0] + w[1] * e[1] + w[2] * e[2]) / le;
    for (int g = 0; g < 3; g++) {
      u[g] -= eu * e[g];
      w[g] -= ew * e[g];
      cu += u[g] * u[g];
      cw += w[g] * w[g];
      uw += u[g] * w[g];
    }
    double an = acos(fmax(-1, fmin(1, uw / sqrt(cu * cw))));
    if (an < amin) {
      amin = an;
      ea = q[i];
      eb = q[j];
      ex = q[x];
      ey = q[y];
    }
  }
  /* the ring from subface to subface (an interior edge's ring closes: not this case) */
  int ends[2] = {-1, -1};
  cv.nt = 0;
  cv.skip = -1;
  cv.t[cv.nt++] = t;
  for (int dir = 0; dir < 2; dir++) {
    int cur = t, from = dir ? ey : ex, to = dir ? ex : ey;
    for (;;) {
      int i = TV(cur)[0] == from ? 0 : TV(cur)[1] == from ? 1 : TV(cur)[2] == from ? 2 : 3;
      if (cst_face_is_sub(c, cur, i)) {
        ends[dir] = to;
        break;
      }
      int nx = TN(cur)[i] >> 2, z = -1;
      if (nx == t || !inside_tet(c, nx) || cv.nt >= 24) return 0;
      for (int k = 0; k < 4; k++) {
        int w = TV(nx)[k];
        if (w != ea && w != eb && w != to) z = w;
      }
      if (z < 0) return 0;
      cv.t[cv.nt++] = nx;
      from = to;
      to = z;
      cur = nx;
    }
  }
  /* the wedge's bisector at e's midpoint (either sense: the wrong one fails the checks) */
  double m[3], u[3], w[3], e[3], le = 0, L;
  for (int g = 0; g < 3; g++) {
    m[g] = 0.5 * (PX(ea)[g] + PX(eb)[g]);
    e[g] = PX(eb)[g] - PX(ea)[g];
    le += e[g] * e[g];
  }
  L = sqrt(le);
  double eu = 0, ew = 0, lu = 0, lw = 0;
  for (int g = 0; g < 3; g++) {
    u[g] = PX(ends[0])[g] - m[g];
    w[g] = PX(ends[1])[g] - m[g];
    eu += u[g] * e[g];
    ew += w[g] * e[g];
  }
  for (int g = 0; g < 3; g++) {
    u[g] -= eu / le * e[g];
    w[g] -= ew / le * e[g];
    lu += u[g] * u[g];
    lw += w[g] * w[g];
  }
  double bis[3], lb = 0;
  for (int g = 0; g < 3; g++) {
    bis[g] = u[g] / sqrt(lu) + w[g] / sqrt(lw);
    lb += bis[g] * bis[g];
  }
  if (!(lb > 1e-12)) return 0;
  static const double hs[5] = {0.5, 0.3, 0.7, 0.2, 0.9};
  double bestq = -1000, bp[3];
  struct icav ring = cv;
  for (int k = 0; k < 10; k++) {
    double p[3], h = (k < 5 ? 1 : -1) * hs[k % 5] * L / sqrt(lb);
    for (int g = 0; g < 3; g++) p[g] = m[g] + h * bis[g];
    cv = ring;
    grow_cavity(c, -1, p, goal, &cv, &bestq, &bestc, bp);
  }
  if (bestq <= -200) return 0;
  return move_insert(c, &bestc, bp, bestq, 0.25 * L, 96, goal, rng);
}

/* Subface split for bad tet t, the last resort of the improvement stage: a tet with a subface
 * next to a sharp surface edge can be beyond every interior operation. Around a surface edge whose
 * fold (the region's angle there) is below twice the goal, two or more tets share that angle, so
 * one of them is below the goal wherever the interior vertices go; one tet alone around the edge
 * is fixed by the surface's vertices and may be bad too. A point p inserted in the plane of one of
 * t's subfaces (barycentric candidates, then random moves inside it) with a cavity grown from t
 * (grow_cavity, never across a subface) can give the edge one tet: the subface becomes three
 * subfaces around p, the surface keeps its geometry (p on the face, in floating point) and p may
 * slide in that plane later (bnd 3, the face's normal). Committed only when the worst new tet
 * beats the worst tet of the cavity. 1 done, 0 not, <0 error. */
static int split_sub(struct cst *c, int t, double goal, uint64_t *rng)
{
  struct dt3 *d = &c->d;
  static _Thread_local struct icav cv, bestc;
  static const double bary[10][3] = {{1 / 3.0, 1 / 3.0, 1 / 3.0}, {0.4, 0.4, 0.2}, {0.4, 0.2, 0.4},
                                     {0.2, 0.4, 0.4}, {0.45, 0.45, 0.1}, {0.45, 0.1, 0.45},
                                     {0.1, 0.45, 0.45}, {0.25, 0.25, 0.5}, {0.25, 0.5, 0.25},
                                     {0.5, 0.25, 0.25}};
  double bestq = -1000, bp[3], bw[3] = {0, 0, 0};
  int bx[3] = {-1, -1, -1};
  for (int i = 0; i < 4; i++) {
    if (!cst_face_is_sub(c, t, i)) continue;
    int x[3], m = 0;
    for (int k = 0; k < 4; k++)
      if (k != i) x[m++] = TV(t)[k];
    cv.skip = t << 2 | i;
    for (int b = 0; b < 10; b++) {
      double p[3], q0 = bestq;
      for (int k = 0; k < 3; k++)
        p[k] = bary[b][0] * PX(x[0])[k] + bary[b][1] * PX(x[1])[k] + bary[b][2] * PX(x[2])[k];
      grow_cavity(c, t, p, goal, &cv, &bestq, &bestc, bp);
      if (bestq > q0) {
        memcpy(bx, x, sizeof bx);
        memcpy(bw, bary[b], sizeof bw);
      }
    }
  }
  if (bestq <= -200 || bx[0] < 0) return 0;
  double qold = 90;
  for (int h = 0; h < bestc.nt; h++) {
    double x = qtet(c, bestc.t[h]);
    if (x < qold) qold = x;
  }
  /* move the point inside the face: barycentric trials in a shrinking box, each weight >= 0.05 */
  double rad = 0.2;
  for (int trial = 0; trial < 96 && bestq < goal; trial++) {
    double w[3], x[3], sw = 0;
    for (int k = 0; k < 3; k++) {
      w[k] = bw[k] + rad * urand(rng);
      sw += w[k];
    }
    int ok = 1;
    for (int k = 0; k < 3; k++) {
      w[k] /= sw;
      if (w[k] < 0.05) ok = 0;
    }
    if (!ok) continue;
    for (int k = 0; k < 3; k++) x[k] = w[0] * PX(bx[0])[k] + w[1] * PX(bx[1])[k] + w[2] * PX(bx[2])[k];
    int wf;
    double v = icav_q(c, &bestc, x, 0, &wf);
    if (v > bestq && icav_q(c, &bestc, x, 1, &wf) > -200) {
      bestq = v;
      memcpy(bp, x, sizeof bp);
      memcpy(bw, w, sizeof bw);
    } else if (trial % 6 == 5)
      rad *= 0.5;
  }
  if (bestq <= qold + 1e-3 || bestc.nf > RMAX) return 0;
  double u[3], w[3], nrm[3];
  for (int k = 0; k < 3; k++) {
    u[k] = PX(bx[1])[k] - PX(bx[0])[k];
    w[k] = PX(bx[2])[k] - PX(bx[0])[k];
  }
  nrm[0] = u[1] * w[2] - u[2] * w[1];
  nrm[1] = u[2] * w[0] - u[0] * w[2];
  nrm[2] = u[0] * w[1] - u[1] * w[0];
  int v = dt3_push_vertex(d, bp);
  if (v < 0) return v;
  if (cst_grow_bnd(c, v + 1)) return TP_ENOMEM;
  c->bnd[v] = 0;
  static _Thread_local int nw[4 * RMAX][4];
  for (int h = 0; h < bestc.nf; h++) {
    int ft = bestc.f[h] >> 2, fi = bestc.f[h] & 3;
    memcpy(nw[h], TV(ft), 4 * sizeof(int));
    nw[h][fi] = v;
  }
  int r = replace_split(c, bestc.t, bestc.nt, nw, bestc.nf, bestc.skip, v);
  if (r) {
    dt3_pop_vertex(d);
    return r < 0 ? r : 0;
  }
  if ((r = cst_set_con(c, v, 3, nrm))) return r;
  c->steiner++;
  c->steiner_surface++;
  return 1;
}


/* local consistency of the inside tets: symmetric adjacency, same face, the apexes on opposite
 * sides (exact); the number of faces that fail */
static int local_check(struct cst *c)
{
  struct dt3 *d = &c->d;
  int bad = 0;
  for (int t = 0; t < d->nt; t++) {
    if (!inside_tet(c, t)) continue;
    for (int i = 0; i < 4; i++) {
      int code = TN(t)[i], u = code >> 2, j = code & 3;
      if (u == d->ghost) continue; /* the surface: nothing behind it */
      if (TN(u)[j] != (t << 2 | i)) { bad++; continue; }
      int k1[3], k2[3];
      key3(TV(t), i, k1);
      key3(TV(u), j, k2);
      if (memcmp(k1, k2, sizeof k1)) { bad++; continue; }
      if (TV(u)[3] == DT3_INF) continue;
      int q[4];
      memcpy(q, TV(t), sizeof q);
      q[i] = TV(u)[j];
      if (orient(c, q) >= 0) bad++;
    }
  }
  return bad;
}
/* the improvement passes: every inside tet below `goal` tries edge removal on its edges, face
 * removal on its faces, pulling its vertices, then a vertex insertion; passes repeat while they
 * make progress */
static int improve(struct cst *c, double goal, int passes, int more, struct tetq_stats *st)
{
  struct dt3 *d = &c->d;
  int rc = 0;
  uint64_t rng = more ? 0xD1B54A32D192ED03ull : 0x9E3779B97F4A7C15ull;
  static const int ed[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  for (int pass = 0; pass < passes; pass++) {
    /* the pass's work list: the inside tets below the goal now, in slot order, one bit each
     * (a tet destroyed before its turn leaves the list: cst_unqueue in replace) */
    int nb = 0, nt0 = d->nt;
    if ((rc = qbit_reset(c, nt0))) goto out;
    for (int t = 0; t < nt0; t++)
      if (inside_tet(c, t) && qtet(c, t) < goal) {
        qbit_set(c, t);
        nb++;
      }
    if (!nb) break;
    int fixed = 0;
    for (int t = 0; t < nt0; t++) {
      if (!qbit_get(c, t) || !inside_tet(c, t)) continue;
      if (qtet(c, t) >= goal) continue;
      int v[4];
      memcpy(v, TV(t), sizeof v);
      int r = 0;
      for (int k = 0; k < 6 && !r; k++) r = edge_remove(c, t, v[ed[k][0]], v[ed[k][1]]);
      for (int i = 0; i < 4 && !r; i++) r = flip23(c, t, i);
      if (r < 0) {
        rc = r;
        goto out;
      }
      if (r) {
        st->flipped++;
        fixed++;
        continue;
      }
      for (int k = 0; k < 4 && !r; k++) r = pull(c, v[k], &rng);
      if (r) {
        st->pulled++;
        fixed++;
        if (qtet(c, t) >= goal) continue;
      }
      r = insert_at(c, t, goal, &rng, more);
      if (!r && more) r = split_sub(c, t, goal, &rng);
      if (!r && more) r = ring_insert(c, t, goal, &rng);
      if (r < 0) {
        rc = r;
        goto out;
      }
      if (r) {
        st->inserted++;
        fixed++;
      }
    }
    if (!fixed) break;
  }
out:
  c->qbits = 0;
  return rc;
}

int tetq_improve(struct cst *c, const struct cdt_opts *o, struct tetq_stats *st, char *err,
                 size_t errlen)
{
  struct dt3 *d = &c->d;
  struct qent *qq = NULL;
  int nq = 0, qcap = 0, rc = 0;
  memset(st, 0, sizeof *st);
  /* (1) refinement, in passes that end with a global recolouring */
  for (int pass = 0; pass < 12; pass++) {
    /* the pass's work list: the bad inside tets now, one bit per slot, taken from the highest
     * slot down (a tet destroyed before its turn leaves the list: cst_unqueue); the tets the
     * insertions make go on a stack qq, which is always taken first */
    nq = 0;
    int dihedral_tries = 0, dihedral_budget = o->sliver_refine;
    int nlist = 0, scan = d->nt;
    if ((rc = qbit_reset(c, d->nt))) goto out;
    for (int t = 0; t < d->nt; t++) {
      const int *q = TV(t);
      if (q[0] == DT3_DEAD || q[3] == DT3_INF || c->col[t] != 1) continue;
      int why = is_bad(c, t, o);
      if (why == 1 || (why == 2 && o->sliver_refine > 0)) {
        qbit_set(c, t);
        nlist++;
      }
    }
    if (!nlist) break;
    int done = 0;
    for (;;) {
      struct qent e;
      if (nq > 0) {
        e = qq[--nq];
        if (memcmp(TV(e.t), e.v, sizeof e.v)) continue; /* gone */
      } else {
        while (scan > 0 && !qbit_get(c, scan - 1)) scan--;
        if (scan == 0) break;
        e.t = --scan;
      }
      if (c->col[e.t] != 1) continue;
      int why = is_bad(c, e.t, o);
      if (!why) continue;
      if (why == 2 && ++dihedral_tries > dihedral_budget) continue;
      if (c->steiner >= c->max_steiner) {
        rc = tp_fail(err, errlen, TP_ERECOVER, "refinement: Steiner point cap %d reached", c->max_steiner);
        goto out;
      }
      int r = refine_one(c, e.t, &qq, &nq, &qcap, o);
      if (r < 0) {
        rc = r;
        if (!*err) tp_fail(err, errlen, rc, "refinement: %s", tp_strerror(r));
        goto out;
      }
      if (r > 0) {
        st->refined++;
        done++;
      }
    }
    if (!done) break;
  }
  /* (2) improvement by flips, smoothing and insertion */
  if (o->min_dihedral > 0 || o->max_dihedral < 180) {
    double goal = o->min_dihedral, g2 = 0.75 * (180 - o->max_dihedral);
    if (g2 < goal) goal = g2;
    if ((rc = improve(c, goal, 8, 0, st))) goto out;
    /* the tets still below the goal (on meshes of masks: a handful with three or four surface
     * vertices, next to the remeshed surface's thinnest triangles), once more with more
     * candidate points and point moves, on a generator of their own: a mesh the passes above
     * finish is not touched, so the shared surfaces' meshes stay as they were */
    if ((rc = improve(c, goal, 4, 1, st))) goto out;
    int nbad = local_check(c);
    if (nbad) { /* cannot happen with the checks above; never hand out an overlapping mesh */
      rc = tp_fail(err, errlen, TP_EINTERNAL, "improvement: %d faces inconsistent", nbad);
      goto out;
    }
  }
  for (int k = 0; k < 3; k++) {
    int n = drop_flat(c);
    st->flipped += n;
    if (!n) break;
  }
out:
  c->qbits = 0;
  free(qq);
  return rc;
}
