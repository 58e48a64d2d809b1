/* tetq: the quality stage (the paper's step 5) on the mesher's state (cdt_int.h).
 *
 * DESIGN. (1) Delaunay refinement: inside tets whose radius-edge ratio exceeds the bound, or whose
 * dihedral angles fall outside [min, max] (a bounded number of tries per pass, since circumcentres
 * alone do not remove every sliver), get their circumcentre inserted. Before committing, the
 * cavity is checked: if it would destroy a subface (the circumcentre encroaches the boundary, or
 * lies beyond it) the point is not inserted and that subface is split instead (cdt__split_sub:
 * its circumcentre, or an encroached facet edge), then the boundary is re-recovered. Interior
 * insertions keep the colouring exactly (the cavity lies in one region); after surface splits the
 * colours of new tets follow from their outer neighbour, and every pass ends with a global
 * recolouring. (2) Sliver elimination, the paper's two cases: (a) a sliver sharing a face with a
 * neighbour whose opposite vertex makes the 2-3 flip better is removed by that flip (the local
 * reconnection); (b) otherwise one of its vertices is pulled: random trial positions in a ball a
 * fraction of the shortest incident edge, accepted only if every incident tet stays positively
 * oriented (exact orient3d) and the worst angle of the vertex's star improves; surface Steiner
 * vertices slide only along their input edge or in their facet's plane, input vertices never
 * move, so the boundary stays the input surface (a subdivision of it). After (2) the mesh is no
 * longer Delaunay, which nothing downstream needs. */
#include "tetq.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cdt.h"
#include "cdt_int.h"
#include "geom.h"
#include "pred.h"
#include "tp_err.h"

#define PX(v) (c->d.xyz + 3 * (size_t)(v))

/* worst-angle quality of a tet, min(min dihedral, 180 - max dihedral), as the monotone proxy
 * -max(max cos, -min cos) over its six dihedral cosines (no acos: this runs in the inner loop of
 * vertex pulling). Higher is better; in [-1, 0]. */
static double tet_q(const double *a, const double *b, const double *e, const double *f)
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
    if (!(l > 0)) return -1;
    n[i][0] /= l;
    n[i][1] /= l;
    n[i][2] /= l;
  }
  double worst = -1;
  for (int i = 0; i < 4; i++)
    for (int j = i + 1; j < 4; j++) {
      double cs = -(n[i][0] * n[j][0] + n[i][1] * n[j][1] + n[i][2] * n[j][2]);
      double m = cs > -cs ? cs : -cs;
      if (m > worst) worst = m;
    }
  return -worst;
}

struct qent { int t, v[4]; };

static int is_bad(struct cdt *c, int t, const struct cdt_opts *o)
{
  const int *q = c->d.tt + 8 * (size_t)t;
  const double *a = PX(q[0]), *b = PX(q[1]), *e = PX(q[2]), *f = PX(q[3]);
  if (o->radius_edge > 0 && geom_tet_radius_edge(a, b, e, f) > o->radius_edge) return 1;
  double mx, mn = geom_tet_min_dihedral(a, b, e, f, &mx);
  return mn < o->min_dihedral || mx > o->max_dihedral ? 2 : 0;
}

static int push_q(struct qent **qq, int *n, int *cap, struct cdt *c, int t)
{
  if (dt3__grow((void **)qq, cap, *n + 1, sizeof **qq)) return TP_ENOMEM;
  struct qent *e = *qq + (*n)++;
  e->t = t;
  memcpy(e->v, c->d.tt + 8 * (size_t)t, 4 * sizeof(int));
  return 0;
}

/* one circumcentre insertion for bad tet t; returns 1 inserted, 0 deferred to a surface split
 * (done here), <0 error */
static int refine_one(struct cdt *c, int t, struct qent **qq, int *nq, int *qcap,
                      const struct cdt_opts *o, const double *at, char *err, size_t errlen)
{
  struct dt3 *d = &c->d;
  const int *q = TV(t);
  double cc[3];
  if (at) memcpy(cc, at, sizeof cc); /* a given point: inserted only if it keeps the boundary */
  else if (geom_tet_circumcentre(PX(q[0]), PX(q[1]), PX(q[2]), PX(q[3]), cc)) return 0;
  int v = dt3_push_vertex(d, cc);
  if (v < 0) return v;
  int s0 = dt3_locate(d, cc, t);
  int r = dt3_cavity(d, v, s0);
  if (r) {
    dt3_pop_vertex(d);
    return r > 0 ? 0 : r;
  }
  /* would the insertion destroy a subface? then split the subface instead */
  uint32_t in = d->stamp;
  int enc = -1;
  for (int h = 0; h < d->ncav && enc < 0; h++) {
    int ct = d->cav[h];
    if (c->col[ct] != 1) enc = -2; /* the cavity reaches outside: must cross the boundary */
    for (int i = 0; i < 4 && enc == -1; i++) {
      int u = TN(ct)[i] >> 2;
      if (d->mark[u] != in || !cdt__face_is_sub(c, ct, i)) continue;
      const int *w = TV(ct);
      int x[3], n = 0;
      for (int k = 0; k < 4; k++)
        if (k != i) x[n++] = w[k];
      enc = cdt__sub_lookup(c, x[0], x[1], x[2]);
    }
  }
  if (enc != -1) {
    dt3_pop_vertex(d);
    if (at) return 0;
    if (enc < 0) { /* find the subface on the way from t to the circumcentre's tet */
      for (int h = 0; h < d->ncav && enc < 0; h++) {
        int ct = d->cav[h];
        for (int i = 0; i < 4 && enc < 0; i++) {
          int u = TN(ct)[i] >> 2;
          if (d->mark[u] != in || !cdt__face_is_sub(c, ct, i)) continue;
          const int *w = TV(ct);
          int x[3], n = 0;
          for (int k = 0; k < 4; k++)
            if (k != i) x[n++] = w[k];
          enc = cdt__sub_lookup(c, x[0], x[1], x[2]);
        }
      }
      if (enc < 0) return 0; /* colours are stale here; the next pass recolours */
    }
    if (c->steiner >= c->max_steiner) return TP_ERECOVER;
    if ((r = cdt__split_sub(c, enc))) return r;
    if ((r = cdt__recover(c, err, errlen))) return r;
    return 0;
  }
  if ((r = dt3_commit(d, v))) return r;
  if (v >= c->bndcap) {
    int old = c->bndcap;
    if (dt3__grow((void **)&c->bnd, &c->bndcap, v + 1, 1)) return TP_ENOMEM;
    memset(c->bnd + old, 0, (size_t)(c->bndcap - old));
  }
  c->bnd[v] = 0;
  if (cdt__grow_col(c)) return TP_ENOMEM;
  int nb = d->nbnd;
  for (int j = 0; j < nb; j++) c->col[d->bnd[j]] = 1;
  c->steiner++;
  for (int j = 0; j < nb; j++) {
    int s = d->bnd[j];
    int why = is_bad(c, s, o);
    if ((why == 1 || (why == 2 && o->sliver_refine > 0)) && push_q(qq, nq, qcap, c, s))
      return TP_ENOMEM;
  }
  return 1;
}

/* the star of vertex v (live tets holding it) into c->tmp; returns its size or -1 */
static int star(struct cdt *c, int v)
{
  struct dt3 *d = &c->d;
  int t0 = dt3_vertex_tet(d, v);
  if (t0 < 0) return -1;
  uint32_t st = dt3_new_stamp(d);
  int n = 0;
  if (dt3__grow((void **)&c->tmp, &c->tmpcap, 64, sizeof(int))) return -1;
  c->tmp[n++] = t0;
  d->mark[t0] = st;
  for (int h = 0; h < n; h++) {
    int t = c->tmp[h];
    for (int i = 0; i < 4; i++) {
      if (TV(t)[i] == v) continue;
      int u = TN(t)[i] >> 2;
      if (d->mark[u] == st) continue;
      d->mark[u] = st;
      if (n == c->tmpcap && dt3__grow((void **)&c->tmp, &c->tmpcap, n + 1, sizeof(int))) return -1;
      c->tmp[n++] = u;
    }
  }
  return n;
}

/* the worst quality over the star (n tets in c->tmp), or -2 if one is not positive */
static double star_q(struct cdt *c, int n, int exact)
{
  double w = 1;
  for (int h = 0; h < n; h++) {
    const int *q = c->d.tt + 8 * (size_t)c->tmp[h];
    if (q[3] < 0) return -1;
    const double *a = PX(q[0]), *b = PX(q[1]), *e = PX(q[2]), *f = PX(q[3]);
    if (exact ? pred_orient3d(a, b, e, f) <= 0 : geom_tet_volume(a, b, e, f) <= 0) return -2;
    double x = tet_q(a, b, e, f);
    if (x < w) w = x;
  }
  return w;
}

/* case (b): pull vertex v; 1 when moved to a better position */
static int pull(struct cdt *c, int v, uint64_t *rng)
{
  int kind = v < c->bndcap ? c->bnd[v] : 0;
  if (kind == 1) return 0; /* input vertices never move */
  int n = star(c, v);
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
  double rad = 0.35 * sqrt(lmin), *con = kind >= 2 ? c->vcon + 3 * (size_t)v : NULL;
  for (int trial = 0; trial < 12; trial++) {
    double dlt[3];
    for (int k = 0; k < 3; k++) {
      *rng ^= *rng << 13;
      *rng ^= *rng >> 7;
      *rng ^= *rng << 17;
      dlt[k] = ((double)(*rng >> 11) / 9007199254740992.0 * 2 - 1) * rad * (trial < 6 ? 1 : 0.3);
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
    if (qq > best && star_q(c, n, 1) > -2) {
      best = qq;
      memcpy(pb, PX(v), sizeof pb);
    }
  }
  memcpy(PX(v), pb, sizeof pb);
  return best > q0;
}

/* Case (a) on the boundary: a flat tet (four coplanar surface points, as the two triangles of a
 * planar cocircular quad give) with two or more faces on the boundary is a local reconnection of
 * the boundary away: dropping it swaps the quad's diagonal, the boundary covers the same plane
 * region and the volume does not change (below 1e-12 of the tet's edge cube). */
static int drop_flat(struct cdt *c)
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

int tetq_improve(struct cdt *c, const struct cdt_opts *o, struct tetq_stats *st, char *err,
                 size_t errlen)
{
  struct dt3 *d = &c->d;
  struct qent *qq = NULL;
  int nq = 0, qcap = 0, rc = 0;
  memset(st, 0, sizeof *st);
  /* (1) refinement, in passes that end with a global recolouring */
  for (int pass = 0; pass < 12; pass++) {
    nq = 0;
    int dihedral_tries = 0, dihedral_budget = o->sliver_refine;
    for (int t = 0; t < d->nt; t++) {
      const int *q = TV(t);
      if (q[0] == DT3_DEAD || q[3] == DT3_INF || c->col[t] != 1) continue;
      int why = is_bad(c, t, o);
      if ((why == 1 || (why == 2 && o->sliver_refine > 0)) && (rc = push_q(&qq, &nq, &qcap, c, t)))
        goto out;
    }
    if (!nq) break;
    int done = 0;
    while (nq > 0) {
      struct qent e = qq[--nq];
      const int *q = TV(e.t);
      if (memcmp(q, e.v, sizeof e.v) || c->col[e.t] != 1) continue; /* gone */
      int why = is_bad(c, e.t, o);
      if (!why) continue;
      if (why == 2 && ++dihedral_tries > dihedral_budget) continue;
      if (c->steiner >= c->max_steiner) {
        snprintf(err, errlen, "refinement: Steiner point cap %d reached", c->max_steiner);
        rc = TP_ERECOVER;
        goto out;
      }
      int r = refine_one(c, e.t, &qq, &nq, &qcap, o, NULL, err, errlen);
      if (r < 0) {
        rc = r;
        if (!*err) snprintf(err, errlen, "refinement: %s", tp_strerror(r));
        goto out;
      }
      if (r > 0) {
        st->refined++;
        done++;
      }
    }
    if ((rc = cdt__colour(c, err, errlen))) goto out;
    if (!done) break;
  }
  /* (1a) boundary slivers over a gentle convex bend: a point inside, below the sliver's centroid
   * along the inward normal of its boundary faces (half its mean edge away), replaces the flat cap
   * by tets to that point (inserted only when its cavity keeps every subface; one pass, since the
   * refused points would be refused again) */
  for (int round = 0; round < 1 && o->min_dihedral > 0; round++) {
    nq = 0;
    for (int t = 0; t < d->nt; t++) {
      const int *q = TV(t);
      if (q[0] == DT3_DEAD || q[3] == DT3_INF || c->col[t] != 1) continue;
      if (!c->bnd[q[0]] || !c->bnd[q[1]] || !c->bnd[q[2]] || !c->bnd[q[3]]) continue;
      double mx, mn = geom_tet_min_dihedral(PX(q[0]), PX(q[1]), PX(q[2]), PX(q[3]), &mx);
      if (mn >= o->min_dihedral && mx <= o->max_dihedral) continue;
      if ((rc = push_q(&qq, &nq, &qcap, c, t))) goto out;
    }
    int n0 = nq;
    if (!n0) break;
    struct qent *cand = malloc((size_t)(n0 ? n0 : 1) * sizeof *cand);
    if (!cand) {
      rc = TP_ENOMEM;
      goto out;
    }
    memcpy(cand, qq, (size_t)n0 * sizeof *cand);
    for (int h = 0; h < n0; h++) {
      const int *q = TV(cand[h].t);
      if (memcmp(q, cand[h].v, sizeof cand[h].v) || c->col[cand[h].t] != 1) continue;
      double nin[3] = {0, 0, 0}, cen[3] = {0, 0, 0}, L = 0;
      for (int i = 0; i < 4; i++) {
        for (int k = 0; k < 3; k++) cen[k] += 0.25 * PX(q[i])[k];
        for (int j = i + 1; j < 4; j++) {
          double l = 0;
          for (int k = 0; k < 3; k++) l += (PX(q[i])[k] - PX(q[j])[k]) * (PX(q[i])[k] - PX(q[j])[k]);
          L += sqrt(l) / 6;
        }
        if (!cdt__face_is_sub(c, cand[h].t, i)) continue;
        /* face i's outward normal as seen from the tet is toward away from q[i]: inward = to q[i] */
        int x[3], m = 0;
        for (int k = 0; k < 4; k++)
          if (k != i) x[m++] = q[k];
        double u[3], w[3];
        for (int k = 0; k < 3; k++) {
          u[k] = PX(x[1])[k] - PX(x[0])[k];
          w[k] = PX(x[2])[k] - PX(x[0])[k];
        }
        double cr[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
        double sgn = 0;
        for (int k = 0; k < 3; k++) sgn += cr[k] * (PX(q[i])[k] - PX(x[0])[k]);
        double l = sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]);
        if (l > 0)
          for (int k = 0; k < 3; k++) nin[k] += (sgn > 0 ? cr[k] : -cr[k]) / l;
      }
      double ln = sqrt(nin[0] * nin[0] + nin[1] * nin[1] + nin[2] * nin[2]);
      if (!(ln > 0)) continue;
      double p[3];
      for (int k = 0; k < 3; k++) p[k] = cen[k] + 0.5 * L * nin[k] / ln;
      if (c->steiner >= c->max_steiner) break;
      int r = refine_one(c, cand[h].t, &qq, &nq, &qcap, o, p, err, errlen);
      if (r < 0) {
        free(cand);
        rc = r;
        goto out;
      }
      if (r > 0) st->refined++;
    }
    free(cand);
  }
  /* (1b) boundary slivers (four surface vertices: nothing can be pulled off the surface) are
   * destroyed by splitting their largest subface, whose circumcentre lies in their sphere; one
   * bounded pass, then the boundary is re-recovered and the tets recoloured */
  if (o->min_dihedral > 0) {
    int budget = c->nsf / 4 + 100, nsplit = 0;
    if ((rc = dt3__grow((void **)&qq, &qcap, d->nt, sizeof *qq))) goto out;
    nq = 0;
    for (int t = 0; t < d->nt; t++) {
      const int *q = TV(t);
      if (q[0] == DT3_DEAD || q[3] == DT3_INF || c->col[t] != 1) continue;
      if (!c->bnd[q[0]] || !c->bnd[q[1]] || !c->bnd[q[2]] || !c->bnd[q[3]]) continue;
      double mx, mn = geom_tet_min_dihedral(PX(q[0]), PX(q[1]), PX(q[2]), PX(q[3]), &mx);
      if (mn >= o->min_dihedral && mx <= o->max_dihedral) continue;
      if ((rc = push_q(&qq, &nq, &qcap, c, t))) goto out;
    }
    for (int h = 0; h < nq && nsplit < budget; h++) {
      const int *q = TV(qq[h].t);
      if (memcmp(q, qq[h].v, sizeof qq[h].v) || c->col[qq[h].t] != 1) continue;
      int best = -1;
      double ba = 0;
      for (int i = 0; i < 4; i++) {
        if (!cdt__face_is_sub(c, qq[h].t, i)) continue;
        int x[3], m = 0;
        for (int k = 0; k < 4; k++)
          if (k != i) x[m++] = q[k];
        double u[3], w[3];
        for (int k = 0; k < 3; k++) {
          u[k] = PX(x[1])[k] - PX(x[0])[k];
          w[k] = PX(x[2])[k] - PX(x[0])[k];
        }
        double cr[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
        double ar = cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2];
        if (ar > ba) {
          ba = ar;
          best = cdt__sub_lookup(c, x[0], x[1], x[2]);
        }
      }
      if (best < 0) continue;
      if (c->steiner >= c->max_steiner) break;
      if ((rc = cdt__split_sub(c, best)) || (rc = cdt__recover(c, err, errlen))) goto out;
      nsplit++;
    }
    st->boundary_splits = nsplit;
    if ((rc = cdt__colour(c, err, errlen))) goto out;
  }
  /* (2) sliver elimination by pulling vertices */
  uint64_t rng = 0x9E3779B97F4A7C15ull;
  for (int round = 0; round < 2; round++) {
    int moved = 0;
    for (int t = 0; t < d->nt; t++) {
      const int *q = TV(t);
      if (q[0] == DT3_DEAD || q[3] == DT3_INF || c->col[t] != 1) continue;
      double mx, mn = geom_tet_min_dihedral(PX(q[0]), PX(q[1]), PX(q[2]), PX(q[3]), &mx);
      if (mn >= o->min_dihedral && mx <= o->max_dihedral) continue;
      int v4[4];
      memcpy(v4, q, sizeof v4);
      for (int k = 0; k < 4; k++)
        if (pull(c, v4[k], &rng)) {
          moved++;
          st->pulled++;
          break;
        }
    }
    if (!moved) break;
  }
  for (int k = 0; k < 3; k++) {
    int n = drop_flat(c);
    st->flipped += n;
    if (!n) break;
  }
out:
  free(qq);
  return rc;
}
