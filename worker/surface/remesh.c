/* remesh: isotropic remeshing with locally checked operations (see remesh.h).
 *
 * DESIGN. The working surface is an indexed triangle list with a dynamic list of incident
 * triangles per vertex; dead triangles and vertices are marked and dropped at the end. Each
 * operation is first described as "these old triangles are replaced by these new ones", the new
 * ones possibly using a scratch vertex S (index nv, one spare slot kept in xyz) at the moved or
 * inserted position, and check() decides it against the guarantees of remesh.h. Only then is it
 * applied. A uniform grid lists, per cell, the triangles whose bounding box touches it; entries
 * go stale when triangles die or move and are filtered at query time (alive and box overlap),
 * and the grid is rebuilt after each pass; a check gathers the live triangles near the change
 * from it once (live_clear) and tests each new triangle against those whose box meets its own.
 * The reference surface has its own static locator (closest point, for projection and the
 * distance bound) and a static grid of sample points (its vertices, triangle centroids and edge
 * midpoints, stored cell by cell) for the reverse distance check; each sample remembers the
 * last live triangle found within the bound of it, tried before the grid at the next check (valid or not,
 * the answer is the same: some live triangle outside the change is within the bound). Dead
 * triangles' grid entries are dropped as the intersection test meets them. Neither changes the
 * output; both shorten the searches. */
#include "remesh.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "geom.h"
#include "sloc.h"
#include "surf.h"
#include "tp_err.h"

void remesh_opts_default(struct remesh_opts *o)
{
  o->edge = 0;
  o->max_dist = 0;
  o->passes = 5;
  o->min_fold = 30;
  o->reshape = 0;
  o->thin = 25;
  o->tip_goal = 20;
  o->clean_dist = 0;
  o->progress = NULL;
  o->progress_ctx = NULL;
}

struct ivec {
  int *p; /* owned */
  int n, cap;
};

static int iv_push(struct ivec *v, int x)
{
  if (v->n == v->cap) {
    int cap = v->cap ? 2 * v->cap : 8;
    int *p = realloc(v->p, (size_t)cap * sizeof(int));
    if (!p) return TP_ENOMEM;
    v->p = p;
    v->cap = cap;
  }
  v->p[v->n++] = x;
  return 0;
}

static void iv_remove(struct ivec *v, int x)
{
  for (int i = 0; i < v->n; i++)
    if (v->p[i] == x) {
      v->p[i] = v->p[--v->n];
      return;
    }
}

struct rm {
  double *xyz;   /* owned: 3*(cap_v) coordinates; slot nv is the scratch vertex */
  int nv, cap_v;
  int *tri;      /* owned: 3*cap_t */
  int nt, cap_t;
  uint8_t *tdead, *vdead; /* owned */
  double *tbox;           /* owned: 6 per triangle (lo, hi), kept current */
  int *stamp, mark;       /* owned: per-triangle visit stamps for candidate dedupe */
  int *tver;              /* owned: per triangle, bumped when its corners move */
  int *ostamp, omark;     /* owned: ostamp[t] == omark marks the old triangles of a check */
  int *cand, ccap;        /* owned: live_clear's candidates (ccap slots) */
  double *cbox;           /* owned: their boxes, 6 each */
  struct ivec *vt;        /* owned: incident triangles per vertex */
  /* triangle grid */
  double lo[3], h;
  int n[3];
  struct ivec *cell; /* owned: n0*n1*n2 */
  /* reference */
  const struct surface *ref;
  struct sloc *loc;
  double *samp;    /* owned: reference sample points (vertices, centroids, edge midpoints),
                      cell by cell */
  int nsamp;
  int *sstart;     /* owned: cell c's samples are samp[sstart[c] .. sstart[c + 1]) (the
                      triangle grid's cells) */
  int *shint;          /* owned: per sample, a triangle last found within tol of it, or -1 */
  int *sver;           /* owned: that triangle's tver when it was found so */
  double L, tol;
  long refused;
  int oom;
  int all_edges; /* check(): test every edge midpoint of the new triangles (flips) */
  int clean;     /* check(): the cleanup's orientation test (normals_ok) */
  double thin;   /* the cleanup's thin-triangle angle, degrees */
  double goal;   /* the cleanup's tip and ear goal, degrees (the thin-triangle flips make no tip below it) */
  int reshape;   /* remesh_opts.reshape: the cleanup's tip collapses and moves, ear moves */
  double fold_c; /* -cos(min_fold): the cosine between adjacent normals below which a fold is
                    too sharp; -2 when the check is off */
};

/* ---- small geometry ---- */

static void sub(const double *a, const double *b, double *r)
{
  r[0] = a[0] - b[0];
  r[1] = a[1] - b[1];
  r[2] = a[2] - b[2];
}

static double dot(const double *a, const double *b)
{
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void cross(const double *a, const double *b, double *r)
{
  r[0] = a[1] * b[2] - a[2] * b[1];
  r[1] = a[2] * b[0] - a[0] * b[2];
  r[2] = a[0] * b[1] - a[1] * b[0];
}

static double dist2(const double *a, const double *b)
{
  double d[3];
  sub(a, b, d);
  return dot(d, d);
}

static void tri_normal(const double *xyz, const int *t, double n[3])
{
  double u[3], w[3];
  sub(xyz + 3 * (size_t)t[1], xyz + 3 * (size_t)t[0], u);
  sub(xyz + 3 * (size_t)t[2], xyz + 3 * (size_t)t[0], w);
  cross(u, w, n);
}

/* smallest angle of a triangle, degrees */
static double min_angle(const double *a, const double *b, const double *c)
{
  const double *P[3] = {a, b, c};
  double m = 180;
  for (int i = 0; i < 3; i++) {
    double u[3], w[3];
    sub(P[(i + 1) % 3], P[i], u);
    sub(P[(i + 2) % 3], P[i], w);
    double nu = sqrt(dot(u, u)), nw = sqrt(dot(w, w));
    if (nu == 0 || nw == 0) return 0;
    double cs = dot(u, w) / (nu * nw);
    if (cs > 1) cs = 1;
    if (cs < -1) cs = -1;
    double ang = acos(cs) * 180 / M_PI;
    if (ang < m) m = ang;
  }
  return m;
}

static double tri_min_angle(const struct rm *r, const int *t)
{
  return min_angle(r->xyz + 3 * (size_t)t[0], r->xyz + 3 * (size_t)t[1], r->xyz + 3 * (size_t)t[2]);
}

/* ---- grid ---- */

static int cell_idx(const struct rm *r, double x, int k)
{
  double f = (x - r->lo[k]) / r->h;
  return f < 0 ? 0 : f >= r->n[k] ? r->n[k] - 1 : (int)f;
}

static void box_of(const struct rm *r, const int *t, double lo[3], double hi[3])
{
  for (int k = 0; k < 3; k++) {
    lo[k] = DBL_MAX;
    hi[k] = -DBL_MAX;
  }
  for (int c = 0; c < 3; c++)
    for (int k = 0; k < 3; k++) {
      double x = r->xyz[3 * (size_t)t[c] + k];
      if (x < lo[k]) lo[k] = x;
      if (x > hi[k]) hi[k] = x;
    }
}

static void grid_insert(struct rm *r, int t)
{
  double *lo = r->tbox + 6 * (size_t)t, *hi = lo + 3;
  box_of(r, r->tri + 3 * (size_t)t, lo, hi);
  int c0[3], c1[3];
  for (int k = 0; k < 3; k++) {
    c0[k] = cell_idx(r, lo[k], k);
    c1[k] = cell_idx(r, hi[k], k);
  }
  for (int z = c0[2]; z <= c1[2]; z++)
    for (int y = c0[1]; y <= c1[1]; y++)
      for (int x = c0[0]; x <= c1[0]; x++) {
        struct ivec *v = &r->cell[(size_t)x + (size_t)r->n[0] * ((size_t)y + (size_t)r->n[1] * z)];
        int have = 0;
        for (int i = 0; i < v->n && !have; i++) have = v->p[i] == t;
        if (!have && iv_push(v, t)) r->oom = 1;
      }
}

/* triangle t's corners moved: a new version (sample hints found before no longer hold) and its
 * cells */
static void moved(struct rm *r, int t)
{
  r->tver[t]++;
  grid_insert(r, t);
}

static void grid_rebuild(struct rm *r)
{
  size_t nc = (size_t)r->n[0] * r->n[1] * r->n[2];
  for (size_t c = 0; c < nc; c++) r->cell[c].n = 0;
  for (int t = 0; t < r->nt; t++)
    if (!r->tdead[t]) grid_insert(r, t);
}

/* ---- the check ---- */

#define MAXNEW 64

/* The fan of v as check() takes a move of v: old its triangles, nw the same with v replaced by the
 * scratch vertex (r->nv, set_scratch), src the identity; returns the fan's size, 0 above MAXNEW */
static int fan_to_scratch(const struct rm *r, int v, int *old, int (*nw)[3], int *src)
{
  const struct ivec *iv = &r->vt[v];
  if (iv->n > MAXNEW) return 0;
  for (int i = 0; i < iv->n; i++) {
    old[i] = iv->p[i];
    for (int k = 0; k < 3; k++) {
      int x = r->tri[3 * (size_t)iv->p[i] + k];
      nw[i][k] = x == v ? r->nv : x;
    }
    src[i] = i;
  }
  return iv->n;
}

static int in_list(const int *l, int n, int x)
{
  for (int i = 0; i < n; i++)
    if (l[i] == x) return 1;
  return 0;
}

/* cosine between the normals of triangles t and u (-1 if one is degenerate: the worst case) */
static double normal_cos(const double *xyz, const int *t, const int *u)
{
  double n[3], m[3];
  tri_normal(xyz, t, n);
  tri_normal(xyz, u, m);
  double d = sqrt(dot(n, n) * dot(m, m));
  if (!(d > 0)) return -1;
  double c = dot(n, m) / d;
  return c < -1 ? -1 : c > 1 ? 1 : c;
}

/* The live triangle, not in skip[0..nskip), that runs edge w->u (u and w real vertices; -1 if
 * none) */
static int tri_on_edge(const struct rm *r, int w, int u, const int *skip, int nskip)
{
  const struct ivec *v = &r->vt[u];
  for (int i = 0; i < v->n; i++) {
    const int *t = r->tri + 3 * (size_t)v->p[i];
    for (int k = 0; k < 3; k++)
      if (t[k] == w && t[(k + 1) % 3] == u) return in_list(skip, nskip, v->p[i]) ? -1 : v->p[i];
  }
  return -1;
}

/* The fold check: the smallest normal cosine (the sharpest adjacent-face angle, 180 - acos) over
 * the edges of the new triangles, each against its neighbour after the change (another new one,
 * or a live triangle outside old), must not be below min(fold_c, the smallest over the edges of
 * the old triangles now). Every edge whose angle the change can alter is an edge of a new
 * triangle, and it was an edge of an old one or did not exist. */
static int fold_ok(const struct rm *r, const int *old, int nold, int (*nw)[3], int nnew)
{
  if (r->fold_c < -1) return 1;
  double cnew = 1;
  for (int i = 0; i < nnew; i++)
    for (int e = 0; e < 3; e++) {
      int u = nw[i][e], w = nw[i][(e + 1) % 3], nb = -1;
      const int *tn = NULL;
      for (int j = 0; j < nnew && !tn; j++)
        for (int k = 0; k < 3; k++)
          if (j != i && nw[j][k] == w && nw[j][(k + 1) % 3] == u) {
            tn = nw[j];
            break;
          }
      if (!tn && u != r->nv && w != r->nv) {
        nb = tri_on_edge(r, w, u, old, nold);
        if (nb >= 0) tn = r->tri + 3 * (size_t)nb;
      }
      if (!tn) return 0; /* an edge with no partner: the surface would open */
      cnew = fmin(cnew, normal_cos(r->xyz, nw[i], tn));
    }
  if (cnew >= r->fold_c) return 1;
  double cold = 1;
  for (int i = 0; i < nold; i++) {
    const int *t = r->tri + 3 * (size_t)old[i];
    for (int e = 0; e < 3; e++) {
      int nb = tri_on_edge(r, t[(e + 1) % 3], t[e], NULL, 0);
      if (nb >= 0) cold = fmin(cold, normal_cos(r->xyz, t, r->tri + 3 * (size_t)nb));
    }
  }
  return cnew >= cold;
}

/* check: each new triangle non-degenerate and turned less than 90 degrees from the one(s) it
 * replaces (src as for check) */
static int normals_ok(struct rm *r, const int *old, int nold, int (*nw)[3], int nnew, const int *src)
{
  for (int i = 0; i < nnew; i++) {
    const int *t = nw[i];
    double n[3];
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) return 0;
    tri_normal(r->xyz, t, n);
    double nl = sqrt(dot(n, n));
    if (!(nl > 0)) return 0;
    /* orientation against the replaced triangle(s) */
    if (r->clean && src[i] < 0) {
      /* the cleanup's flips and removals across a crease (two old triangles 90 degrees apart or
       * more, where every new triangle turns by 90 from one of them): within 90 degrees of the
       * replaced patch's area-weighted normal and of one of its triangles; the fold check keeps
       * the new triangles from folding over their neighbours */
      double sum[3] = {0, 0, 0};
      int one = 0;
      for (int j = 0; j < nold; j++) {
        double on[3];
        tri_normal(r->xyz, r->tri + 3 * (size_t)old[j], on);
        for (int k = 0; k < 3; k++) sum[k] += on[k];
        one |= dot(n, on) > 0;
      }
      if (!one || dot(n, sum) <= 0) return 0;
      continue;
    }
    for (int j = src[i] < 0 ? 0 : src[i]; j < (src[i] < 0 ? nold : src[i] + 1); j++) {
      double on[3];
      tri_normal(r->xyz, r->tri + 3 * (size_t)old[j], on);
      if (dot(n, on) <= 0) return 0;
    }
  }
  return 1;
}

/* check: new triangle i (nw[i]) within tol of the reference (centroid, and the midpoints of its
 * edges at the moved/new vertex, or all for a flip) and intersecting no other new triangle; its
 * box into lo, hi */
static int new_tri_ok(struct rm *r, int (*nw)[3], int i, double lo[3], double hi[3])
{
  const int *t = nw[i];
  /* distance of the centroid and edge midpoints to the reference */
  const double *P[3] = {r->xyz + 3 * (size_t)t[0], r->xyz + 3 * (size_t)t[1],
                        r->xyz + 3 * (size_t)t[2]};
  double cen[3];
  for (int k = 0; k < 3; k++) cen[k] = (P[0][k] + P[1][k] + P[2][k]) / 3;
  if (!sloc_within(r->loc, cen, r->tol)) return 0;
  /* an edge that existed before, with both ends in place, was checked when it was made (or is
   * the reference's own): only edges at the moved/new vertex S, or all for a flip */
  for (int e = 0; e < 3; e++) {
    if (!r->all_edges && t[e] != r->nv && t[(e + 1) % 3] != r->nv) continue;
    double m[3];
    for (int k = 0; k < 3; k++) m[k] = 0.5 * (P[e][k] + P[(e + 1) % 3][k]);
    if (!sloc_within(r->loc, m, r->tol)) return 0;
  }
  box_of(r, t, lo, hi);
  for (int j = 0; j < i; j++)
    if (surf_tri_tri_v(r->xyz, t, nw[j])) return 0;
  return 1;
}

/* check: no new triangle (boxes nb[i], not grown) intersects a live triangle nearby but the old
 * ones. The live triangles whose boxes meet the new ones' box (blo, bhi) are gathered once from
 * the grid (dead entries leave the cells scanned), then each new triangle is tested exactly
 * against those whose box meets its own. */
static int live_clear(struct rm *r, int (*nw)[3], int nnew, double (*nb)[6], const double *blo,
                      const double *bhi)
{
  int c0[3], c1[3], nc = 0;
  for (int k = 0; k < 3; k++) {
    c0[k] = cell_idx(r, blo[k], k);
    c1[k] = cell_idx(r, bhi[k], k);
  }
  r->mark++;
  for (int z = c0[2]; z <= c1[2]; z++)
    for (int y = c0[1]; y <= c1[1]; y++)
      for (int x = c0[0]; x <= c1[0]; x++) {
        struct ivec *v =
            &r->cell[(size_t)x + (size_t)r->n[0] * ((size_t)y + (size_t)r->n[1] * z)];
        for (int a = 0; a < v->n; a++) {
          int u = v->p[a];
          if (r->tdead[u]) {
            /* a dead triangle stays dead: its entry goes now rather than at the pass's rebuild
             * (collapses leave cells holding several dead entries per live one) */
            v->p[a--] = v->p[--v->n];
            continue;
          }
          if (r->stamp[u] == r->mark) continue;
          r->stamp[u] = r->mark;
          /* stale entries of moved triangles are filtered by the box test */
          const double *ul = r->tbox + 6 * (size_t)u, *uh = ul + 3;
          if (ul[0] > bhi[0] || ul[1] > bhi[1] || ul[2] > bhi[2] || uh[0] < blo[0] ||
              uh[1] < blo[1] || uh[2] < blo[2])
            continue;
          if (r->ostamp[u] == r->omark) continue; /* old */
          if (nc == r->ccap) {
            int cap = r->ccap ? 2 * r->ccap : 256;
            int *ci = realloc(r->cand, (size_t)cap * sizeof(int));
            if (ci) r->cand = ci;
            double *cb = ci ? realloc(r->cbox, 6 * (size_t)cap * sizeof(double)) : NULL;
            if (cb) r->cbox = cb;
            if (!ci || !cb) return r->oom = 1, 0;
            r->ccap = cap;
          }
          r->cand[nc] = u;
          memcpy(r->cbox + 6 * (size_t)nc, ul, 6 * sizeof(double));
          nc++;
        }
      }
  for (int i = 0; i < nnew; i++) {
    const double *lo = nb[i], *hi = lo + 3;
    for (int j = 0; j < nc; j++) {
      const double *ul = r->cbox + 6 * (size_t)j, *uh = ul + 3;
      if (ul[0] > hi[0] || ul[1] > hi[1] || ul[2] > hi[2] || uh[0] < lo[0] || uh[1] < lo[1] ||
          uh[2] < lo[2])
        continue;
      if (surf_tri_tri_v(r->xyz, nw[i], r->tri + 3 * (size_t)r->cand[j])) return 0;
    }
  }
  return 1;
}

/* check: reference sample si (at p), near an old triangle, within tol of a new triangle (boxes
 * nbox) or of another live one outside the old ones (ostamp): the hint shint[si] without a test
 * when it has not moved since it was found within tol (sver), else the new triangles, the hint
 * tested, then the cells around p; a hit found there becomes the hint */
static int sample_covered(struct rm *r, int si, const double *p, int (*nw)[3], int nnew, double (*nbox)[6])
{
  double t2 = r->tol * r->tol;
  double q[3]; /* closest point, unused: the distance decides */
  int ok = 0, h = r->shint[si];
  /* the hint as it was found, alive and staying: still within tol */
  if (h >= 0 && !r->tdead[h] && r->ostamp[h] != r->omark && r->tver[h] == r->sver[si]) return 1;
  for (int i = 0; i < nnew && !ok; i++) {
    const int *t = nw[i];
    if (p[0] < nbox[i][0] || p[1] < nbox[i][1] || p[2] < nbox[i][2] || p[0] > nbox[i][3] ||
        p[1] > nbox[i][4] || p[2] > nbox[i][5])
      continue;
    ok = geom_tri_closest(p, r->xyz + 3 * (size_t)t[0], r->xyz + 3 * (size_t)t[1],
                          r->xyz + 3 * (size_t)t[2], q) <= t2;
  }
  /* else: any other live triangle near p; first the one found for p last time (a check
   * near p usually finds the same one, and the answer is the same whichever it finds) */
  if (!ok && h >= 0 && !r->tdead[h] && r->ostamp[h] != r->omark) {
    const int *t = r->tri + 3 * (size_t)h;
    ok = geom_tri_closest(p, r->xyz + 3 * (size_t)t[0], r->xyz + 3 * (size_t)t[1],
                          r->xyz + 3 * (size_t)t[2], q) <= t2;
    if (ok) r->sver[si] = r->tver[h];
  }
  if (!ok) {
    int d0[3], d1[3];
    for (int k = 0; k < 3; k++) {
      d0[k] = cell_idx(r, p[k] - r->tol, k);
      d1[k] = cell_idx(r, p[k] + r->tol, k);
    }
    for (int zz = d0[2]; zz <= d1[2] && !ok; zz++)
      for (int yy = d0[1]; yy <= d1[1] && !ok; yy++)
        for (int xx = d0[0]; xx <= d1[0] && !ok; xx++) {
          const struct ivec *v = &r->cell[(size_t)xx + (size_t)r->n[0] *
                                                           ((size_t)yy + (size_t)r->n[1] * zz)];
          for (int a = 0; a < v->n && !ok; a++) {
            int u = v->p[a];
            if (r->tdead[u]) continue;
            const double *ub = r->tbox + 6 * (size_t)u;
            if (p[0] < ub[0] - r->tol || p[1] < ub[1] - r->tol || p[2] < ub[2] - r->tol ||
                p[0] > ub[3] + r->tol || p[1] > ub[4] + r->tol || p[2] > ub[5] + r->tol)
              continue;
            if (r->ostamp[u] == r->omark) continue; /* old */
            const int *t = r->tri + 3 * (size_t)u;
            ok = geom_tri_closest(p, r->xyz + 3 * (size_t)t[0], r->xyz + 3 * (size_t)t[1],
                                  r->xyz + 3 * (size_t)t[2], q) <= t2;
            if (ok) {
              r->shint[si] = u;
              r->sver[si] = r->tver[u];
            }
          }
        }
  }
  return ok;
}

/* Whether replacing triangles old[0..nold) by nw[0..nnew) keeps every guarantee. The scratch
 * vertex nv holds the moved/new position when a new triangle uses it. src[i] is the index in old
 * of the triangle new triangle i replaces (its normal must not turn by 90 degrees or more), or -1
 * for all of them. */
static int check(struct rm *r, const int *old, int nold, int (*nw)[3], int nnew, const int *src)
{
  double blo[3] = {DBL_MAX, DBL_MAX, DBL_MAX}, bhi[3] = {-DBL_MAX, -DBL_MAX, -DBL_MAX};
  double nbox[2 * MAXNEW][6]; /* new triangles' boxes, grown by tol */
  double tb[2 * MAXNEW][6];   /* and as they are */
  if (!normals_ok(r, old, nold, nw, nnew, src)) return 0;
  if (!fold_ok(r, old, nold, nw, nnew)) return 0;
  for (int i = 0; i < nnew; i++) {
    double *lo = tb[i], *hi = lo + 3;
    if (!new_tri_ok(r, nw, i, lo, hi)) return 0;
    for (int k = 0; k < 3; k++) {
      nbox[i][k] = lo[k] - r->tol;
      nbox[i][3 + k] = hi[k] + r->tol;
    }
    for (int k = 0; k < 3; k++) {
      blo[k] = fmin(blo[k], lo[k]);
      bhi[k] = fmax(bhi[k], hi[k]);
    }
  }
  r->omark++;
  for (int i = 0; i < nold; i++) r->ostamp[old[i]] = r->omark;
  if (!live_clear(r, nw, nnew, tb, blo, bhi)) return 0;
  /* old triangles' region too: reference samples they covered must stay covered */
  for (int i = 0; i < nold; i++) {
    const double *lo = r->tbox + 6 * (size_t)old[i], *hi = lo + 3;
    for (int k = 0; k < 3; k++) {
      blo[k] = fmin(blo[k], lo[k]);
      bhi[k] = fmax(bhi[k], hi[k]);
    }
  }
  int c0[3], c1[3];
  for (int k = 0; k < 3; k++) {
    c0[k] = cell_idx(r, blo[k] - r->tol, k);
    c1[k] = cell_idx(r, bhi[k] + r->tol, k);
  }
  for (int z = c0[2]; z <= c1[2]; z++)
    for (int y = c0[1]; y <= c1[1]; y++)
      for (int x = c0[0]; x <= c1[0]; x++) {
        size_t c = (size_t)x + (size_t)r->n[0] * ((size_t)y + (size_t)r->n[1] * z);
        for (int si = r->sstart[c]; si < r->sstart[c + 1]; si++) {
          const double *p = r->samp + 3 * (size_t)si;
          if (p[0] < blo[0] - r->tol || p[1] < blo[1] - r->tol || p[2] < blo[2] - r->tol ||
              p[0] > bhi[0] + r->tol || p[1] > bhi[1] + r->tol || p[2] > bhi[2] + r->tol)
            continue;
          /* a sample farther than tol from every old triangle was covered by triangles that stay */
          int near_old = 0;
          for (int i = 0; i < nold && !near_old; i++) {
            const double *ob = r->tbox + 6 * (size_t)old[i];
            near_old = !(p[0] < ob[0] - r->tol || p[1] < ob[1] - r->tol || p[2] < ob[2] - r->tol ||
                         p[0] > ob[3] + r->tol || p[1] > ob[4] + r->tol || p[2] > ob[5] + r->tol);
          }
          if (near_old && !sample_covered(r, si, p, nw, nnew, nbox)) return 0;
        }
      }
  return 1;
}

/* ---- topology helpers ---- */

static int add_vertex(struct rm *r, const double *p)
{
  if (r->nv + 2 > r->cap_v) {
    int cap = 2 * r->cap_v;
    double *x = realloc(r->xyz, 3 * (size_t)cap * sizeof(double));
    if (!x) return -1;
    r->xyz = x;
    uint8_t *d = realloc(r->vdead, (size_t)cap);
    if (!d) return -1;
    r->vdead = d;
    struct ivec *v = realloc(r->vt, (size_t)cap * sizeof *v);
    if (!v) return -1;
    r->vt = v;
    memset(r->vt + r->cap_v, 0, (size_t)(cap - r->cap_v) * sizeof *v);
    r->cap_v = cap;
  }
  int id = r->nv++;
  memcpy(r->xyz + 3 * (size_t)id, p, 3 * sizeof(double));
  r->vdead[id] = 0;
  r->vt[id].n = 0;
  return id;
}

/* one per-triangle int array grown from old to cap entries; zero: the new entries start at 0 */
static int grow_ints(int **p, int old, int cap, int zero)
{
  int *q = realloc(*p, (size_t)cap * sizeof(int));
  if (!q) return -1;
  if (zero) memset(q + old, 0, (size_t)(cap - old) * sizeof(int));
  *p = q;
  return 0;
}

static int add_tri(struct rm *r, int a, int b, int c)
{
  if (r->nt + 1 > r->cap_t) {
    int cap = 2 * r->cap_t;
    int *t = realloc(r->tri, 3 * (size_t)cap * sizeof(int));
    if (!t) return -1;
    r->tri = t;
    uint8_t *d = realloc(r->tdead, (size_t)cap);
    if (!d) return -1;
    r->tdead = d;
    double *b = realloc(r->tbox, 6 * (size_t)cap * sizeof(double));
    if (!b) return -1;
    r->tbox = b;
    if (grow_ints(&r->stamp, r->cap_t, cap, 1) || grow_ints(&r->tver, r->cap_t, cap, 0) ||
        grow_ints(&r->ostamp, r->cap_t, cap, 1))
      return -1;
    r->cap_t = cap;
  }
  int id = r->nt++;
  r->tri[3 * (size_t)id] = a;
  r->tri[3 * (size_t)id + 1] = b;
  r->tri[3 * (size_t)id + 2] = c;
  r->tdead[id] = 0;
  r->tver[id] = 0;
  if (iv_push(&r->vt[a], id) || iv_push(&r->vt[b], id) || iv_push(&r->vt[c], id)) return -1;
  grid_insert(r, id);
  return id;
}

static void kill_tri(struct rm *r, int t)
{
  r->tdead[t] = 1;
  for (int k = 0; k < 3; k++) iv_remove(&r->vt[r->tri[3 * (size_t)t + k]], t);
}

/* The two triangles on edge ab: t0 runs a->b, t1 b->a; c, d their third vertices. */
static int edge_tris(const struct rm *r, int a, int b, int *t0, int *t1, int *c, int *d)
{
  *t0 = *t1 = -1;
  const struct ivec *v = &r->vt[a];
  for (int i = 0; i < v->n; i++) {
    const int *t = r->tri + 3 * (size_t)v->p[i];
    for (int k = 0; k < 3; k++)
      if (t[k] == a) {
        if (t[(k + 1) % 3] == b) {
          *t0 = v->p[i];
          *c = t[(k + 2) % 3];
        } else if (t[(k + 2) % 3] == b) {
          *t1 = v->p[i];
          *d = t[(k + 1) % 3];
        }
      }
  }
  return *t0 >= 0 && *t1 >= 0 && *t0 != *t1;
}

/* neighbours of v into out (unique), returns count (capped) */
static int ring(const struct rm *r, int v, int *out, int cap)
{
  int n = 0;
  const struct ivec *iv = &r->vt[v];
  for (int i = 0; i < iv->n; i++) {
    const int *t = r->tri + 3 * (size_t)iv->p[i];
    for (int k = 0; k < 3; k++)
      if (t[k] != v && !in_list(out, n, t[k]) && n < cap) out[n++] = t[k];
  }
  return n;
}

static void set_scratch(struct rm *r, const double *p)
{
  memcpy(r->xyz + 3 * (size_t)r->nv, p, 3 * sizeof(double));
}

static void project(const struct rm *r, const double *p, double *q)
{
  /* p is a midpoint or a smoothed position next to the surface: the nearest cells first (the
   * closest point is the same, the search much smaller) */
  if (sloc_closest_within(r->loc, p, 2 * r->tol, q, NULL) == HUGE_VAL &&
      sloc_closest_within(r->loc, p, r->L, q, NULL) == HUGE_VAL)
    sloc_closest(r->loc, p, q, NULL);
}

/* ---- operations ---- */

static int do_split(struct rm *r, int a, int b)
{
  int t0, t1, c, d;
  if (!edge_tris(r, a, b, &t0, &t1, &c, &d)) return 0;
  double m[3], q[3];
  for (int k = 0; k < 3; k++) m[k] = 0.5 * (r->xyz[3 * (size_t)a + k] + r->xyz[3 * (size_t)b + k]);
  project(r, m, q);
  set_scratch(r, q);
  int S = r->nv;
  int nw[4][3] = {{a, S, c}, {S, b, c}, {b, S, d}, {S, a, d}};
  int old[2] = {t0, t1}, src[4] = {0, 0, 1, 1};
  if (!check(r, old, 2, nw, 4, src)) {
    r->refused++;
    return 0;
  }
  int v = add_vertex(r, q);
  if (v < 0) return r->oom = 1, 0;
  kill_tri(r, t0);
  kill_tri(r, t1);
  if (add_tri(r, a, v, c) < 0 || add_tri(r, v, b, c) < 0 || add_tri(r, b, v, d) < 0 ||
      add_tri(r, v, a, d) < 0)
    return r->oom = 1, 0;
  return 1;
}

/* collapse edge ab: b survives. to == 0: at the projected midpoint (Botsch-Kobbelt), new edges
 * at most 4/3 L, refused if the fan's worst angle falls below 0.7 min(its old one, 30); to == 1:
 * at b's own position (a half-edge collapse: the surface keeps b, already on the reference),
 * applied only if the fan's worst angle rises (the cleanup of thin triangles) */

static int do_collapse(struct rm *r, int a, int b, int to)
{
  int t0, t1, c, d;
  if (!edge_tris(r, a, b, &t0, &t1, &c, &d) || c == d) return 0;
  int ra[MAXNEW], rb[MAXNEW];
  int na = ring(r, a, ra, MAXNEW), nb = ring(r, b, rb, MAXNEW);
  if (na >= MAXNEW || nb >= MAXNEW) return 0;
  /* link condition: common neighbours exactly c and d */
  int common = 0;
  for (int i = 0; i < na; i++)
    if (in_list(rb, nb, ra[i])) common++;
  if (common != 2) return 0;
  if (na + nb - 4 < 3 || (int)r->vt[c].n - 1 < 3 || (int)r->vt[d].n - 1 < 3) return 0;
  double m[3], q[3];
  if (to) {
    memcpy(q, r->xyz + 3 * (size_t)b, sizeof q);
  } else {
    for (int k = 0; k < 3; k++) m[k] = 0.5 * (r->xyz[3 * (size_t)a + k] + r->xyz[3 * (size_t)b + k]);
    project(r, m, q);
  }
  /* no new edge longer than 4/3 L */
  double hi2 = (4.0 / 3 * r->L) * (4.0 / 3 * r->L);
  for (int i = 0; i < na; i++)
    if (dist2(q, r->xyz + 3 * (size_t)ra[i]) > hi2) return 0;
  for (int i = 0; i < nb; i++)
    if (dist2(q, r->xyz + 3 * (size_t)rb[i]) > hi2) return 0;
  set_scratch(r, q);
  int S = r->nv, old[2 * MAXNEW], nold = 0, nw[2 * MAXNEW][3], nnew = 0, src[2 * MAXNEW];
  double amin_old = 180, amin_new = 180;
  for (int pass = 0; pass < 2; pass++) {
    const struct ivec *iv = &r->vt[pass ? b : a];
    for (int i = 0; i < iv->n; i++) {
      int t = iv->p[i];
      if (in_list(old, nold, t)) continue;
      old[nold++] = t;
      if (t == t0 || t == t1) continue;
      for (int k = 0; k < 3; k++) {
        int x = r->tri[3 * (size_t)t + k];
        nw[nnew][k] = (x == a || x == b) ? S : x;
      }
      src[nnew] = nold - 1;
      amin_old = fmin(amin_old, tri_min_angle(r, r->tri + 3 * (size_t)t));
      amin_new = fmin(amin_new, tri_min_angle(r, nw[nnew]));
      nnew++;
    }
  }
  /* no collapse into thin triangles (smoothing and flips could not always repair them); a tip's
   * collapse (to 2) as a tip's removal: not thinner than min(thin, the fans' worst) */
  if (to == 2 ? amin_new < fmin(r->thin, amin_old) : to ? !(amin_new > amin_old) : amin_new < 0.7 * fmin(amin_old, 30.0))
    return 0;
  if (!check(r, old, nold, nw, nnew, src)) {
    r->refused++;
    return 0;
  }
  /* apply: b takes the position, a's triangles move to b */
  memcpy(r->xyz + 3 * (size_t)b, q, 3 * sizeof(double));
  kill_tri(r, t0);
  kill_tri(r, t1);
  struct ivec *va = &r->vt[a];
  for (int i = 0; i < va->n; i++) {
    int t = va->p[i];
    for (int k = 0; k < 3; k++)
      if (r->tri[3 * (size_t)t + k] == a) r->tri[3 * (size_t)t + k] = b;
    if (iv_push(&r->vt[b], t)) return r->oom = 1, 0;
  }
  va->n = 0;
  r->vdead[a] = 1;
  for (int i = 0; i < r->vt[b].n; i++) moved(r, r->vt[b].p[i]);
  return 1;
}

static int valence(const struct rm *r, int v)
{
  return r->vt[v].n; /* closed manifold: triangles around v = edges at v */
}

/* whether v of valence 4, its edge to x flipped away, would be a tip whose tetrahedron is within
 * [goal, 180 - goal] (the cleanup's goal) */
static int tip_ok_without(const struct rm *r, int v, int x)
{
  int l[4], m[3], n = ring(r, v, l, 4), k = 0;
  if (n != 4) return 1;
  for (int i = 0; i < 4; i++)
    if (l[i] != x && k < 3) m[k++] = l[i];
  if (k != 3) return 1;
  double mx, mn = geom_tet_min_dihedral(r->xyz + 3 * (size_t)v, r->xyz + 3 * (size_t)m[0],
                                        r->xyz + 3 * (size_t)m[1], r->xyz + 3 * (size_t)m[2], &mx);
  return mn >= r->goal && mx <= 180 - r->goal;
}

/* angle_only: 1 flips whenever the smaller angle of the pair grows (no valence criterion); 2
 * whenever it does not fall below min(its old value, r->thin) (the cleanup's ear flips, wanted
 * for the tetrahedron they remove, not for the triangles) */
static int do_flip(struct rm *r, int a, int b, int angle_only)
{
  int t0, t1, c, d;
  if (!edge_tris(r, a, b, &t0, &t1, &c, &d) || c == d) return 0;
  int va = valence(r, a), vb = valence(r, b), vc = valence(r, c), vd = valence(r, d);
  if (va <= 3 || vb <= 3) return 0;
  /* c-d must not be an edge already */
  const struct ivec *iv = &r->vt[c];
  for (int i = 0; i < iv->n; i++)
    for (int k = 0; k < 3; k++)
      if (r->tri[3 * (size_t)iv->p[i] + k] == d) return 0;
  int before = (va - 6) * (va - 6) + (vb - 6) * (vb - 6) + (vc - 6) * (vc - 6) + (vd - 6) * (vd - 6);
  int after = (va - 7) * (va - 7) + (vb - 7) * (vb - 7) + (vc - 5) * (vc - 5) + (vd - 5) * (vd - 5);
  int nw[2][3] = {{c, a, d}, {d, b, c}};
  double amin_old = fmin(tri_min_angle(r, r->tri + 3 * (size_t)t0), tri_min_angle(r, r->tri + 3 * (size_t)t1));
  double amin_new = fmin(tri_min_angle(r, nw[0]), tri_min_angle(r, nw[1]));
  /* towards valence 6 without a worse angle, or a clearly better angle without worse valence */
  /* the thin-triangle flips make no tip below the goal (they would undo a tip's flip) */
  if (angle_only == 1 && r->reshape && ((va == 4 && !tip_ok_without(r, a, b)) || (vb == 4 && !tip_ok_without(r, b, a))))
    return 0;
  int want = angle_only == 2 ? amin_new >= fmin(amin_old, r->thin)
             : angle_only ? amin_new > amin_old + 0.5
                        : (after < before && amin_new >= amin_old) ||
                              (after <= before && amin_new > amin_old + 1.0) || amin_new > amin_old + 10.0;
  if (!want) return 0;
  int old[2] = {t0, t1}, src[2] = {-1, -1};
  r->all_edges = 1;
  int ok = check(r, old, 2, nw, 2, src);
  r->all_edges = 0;
  if (!ok) {
    r->refused++;
    return 0;
  }
  kill_tri(r, t0);
  kill_tri(r, t1);
  if (add_tri(r, c, a, d) < 0 || add_tri(r, d, b, c) < 0) return r->oom = 1, 0;
  return 1;
}

static int do_smooth(struct rm *r, int v)
{
  int nb[MAXNEW];
  int n = ring(r, v, nb, MAXNEW);
  if (n < 3 || n >= MAXNEW) return 0;
  double c[3] = {0, 0, 0}, nrm[3] = {0, 0, 0};
  for (int i = 0; i < n; i++)
    for (int k = 0; k < 3; k++) c[k] += r->xyz[3 * (size_t)nb[i] + k] / n;
  const struct ivec *iv = &r->vt[v];
  for (int i = 0; i < iv->n; i++) {
    double fn[3];
    tri_normal(r->xyz, r->tri + 3 * (size_t)iv->p[i], fn);
    for (int k = 0; k < 3; k++) nrm[k] += fn[k];
  }
  double nl = sqrt(dot(nrm, nrm));
  if (!(nl > 0)) return 0;
  for (int k = 0; k < 3; k++) nrm[k] /= nl;
  const double *p = r->xyz + 3 * (size_t)v;
  double d[3], t[3], q[3];
  sub(c, p, d);
  double dn = dot(d, nrm);
  for (int k = 0; k < 3; k++) t[k] = p[k] + 0.5 * (d[k] - dn * nrm[k]);
  project(r, t, q);
  if (dist2(q, p) < 1e-12 * r->L * r->L) return 0;
  set_scratch(r, q);
  int old[MAXNEW], nw[MAXNEW][3], src[MAXNEW], nn = fan_to_scratch(r, v, old, nw, src);
  if (!nn) return 0;
  /* smoothing must not make the worst angle of the fan worse than it is */
  double amin_old = 180, amin_new = 180;
  for (int i = 0; i < nn; i++) {
    amin_old = fmin(amin_old, tri_min_angle(r, r->tri + 3 * (size_t)old[i]));
    amin_new = fmin(amin_new, tri_min_angle(r, nw[i]));
  }
  if (amin_new < amin_old && amin_new < 25) return 0;
  if (!check(r, old, nn, nw, nn, src)) {
    r->refused++;
    return 0;
  }
  memcpy(r->xyz + 3 * (size_t)v, q, 3 * sizeof(double));
  for (int i = 0; i < iv->n; i++) moved(r, iv->p[i]);
  return 1;
}

/* Removal of a vertex of valence 3: its three triangles (v a b), (v b c), (v c a) become (a b c).
 * Such a vertex is a tip of the surface: the tetrahedron (v a b c) is the only one that can hold
 * its three faces, so its six dihedral angles are fixed by the surface and no tetrahedral
 * improvement can change them (a low tip over a nearly flat base is a sliver, a sharp one has the
 * surface's fold angles). Applied when check() allows it (within tol both ways, no intersection,
 * the fold bound) and the new triangle is not thinner than min(thin, the fan's worst). */
static int do_remove3(struct rm *r, int v, double thin)
{
  const struct ivec *iv = &r->vt[v];
  if (iv->n != 3) return 0;
  int old[3] = {iv->p[0], iv->p[1], iv->p[2]}, xs[3], ys[3];
  double amin_old = 180;
  for (int i = 0; i < 3; i++) {
    const int *t = r->tri + 3 * (size_t)old[i];
    int k = t[0] == v ? 0 : t[1] == v ? 1 : 2;
    xs[i] = t[(k + 1) % 3];
    ys[i] = t[(k + 2) % 3];
    amin_old = fmin(amin_old, tri_min_angle(r, t));
  }
  /* the link runs a -> b -> c -> a in the fan's turning sense */
  int a = xs[0], b = ys[0], c = -1;
  for (int i = 1; i < 3; i++)
    if (xs[i] == b) c = ys[i];
  if (c < 0 || c == a) return 0;
  int closes = 0;
  for (int i = 1; i < 3; i++) closes |= xs[i] == c && ys[i] == a;
  if (!closes) return 0;
  /* a, b, c keep valence >= 3 (so (v a b c) is not a closed component of four triangles) */
  if (valence(r, a) < 4 || valence(r, b) < 4 || valence(r, c) < 4) return 0;
  int nw[1][3] = {{a, b, c}}, src[1] = {-1};
  if (tri_min_angle(r, nw[0]) < fmin(thin, amin_old)) return 0;
  if (!check(r, old, 3, nw, 1, src)) {
    r->refused++;
    return 0;
  }
  for (int i = 0; i < 3; i++) kill_tri(r, old[i]);
  r->vdead[v] = 1;
  if (add_tri(r, a, b, c) < 0) return r->oom = 1, 0;
  return 1;
}

/* The tetrahedron a tip of valence 3 forces (v and its link a b c): its smallest dihedral angle
 * and, with max, its largest (degrees); 180 when v has another valence */
static double tip_quality(const struct rm *r, int v, double *max)
{
  *max = 0;
  const struct ivec *iv = &r->vt[v];
  if (iv->n != 3) return 180;
  int l[3], n = ring(r, v, l, 3);
  if (n != 3) return 180;
  return geom_tet_min_dihedral(r->xyz + 3 * (size_t)v, r->xyz + 3 * (size_t)l[0], r->xyz + 3 * (size_t)l[1],
                               r->xyz + 3 * (size_t)l[2], max);
}

/* a tip v of valence 3 whose tetrahedron is below the goal: raised to valence 4 by flipping one
 * of its link edges (the edge a-b of (v a b) to v-x, x across it), the flip kept when check()
 * allows it and the two new triangles are not thinner than min(thin, the old pair's worst) */
static int tip_flip(struct rm *r, int v, double thin)
{
  const struct ivec *iv = &r->vt[v];
  if (iv->n != 3) return 0;
  int tris[3] = {iv->p[0], iv->p[1], iv->p[2]};
  for (int i = 0; i < 3; i++) {
    const int *t = r->tri + 3 * (size_t)tris[i];
    int k = t[0] == v ? 0 : t[1] == v ? 1 : 2, a = t[(k + 1) % 3], b = t[(k + 2) % 3];
    int t0, t1, c, d;
    if (!edge_tris(r, a, b, &t0, &t1, &c, &d) || c != v || d == v) continue;
    if (valence(r, a) <= 3 || valence(r, b) <= 3) continue;
    const struct ivec *ic = &r->vt[d];
    int exists = 0;
    for (int j = 0; j < ic->n && !exists; j++)
      for (int kk = 0; kk < 3; kk++)
        if (r->tri[3 * (size_t)ic->p[j] + kk] == v) exists = 1;
    if (exists) continue;
    int nw[2][3] = {{v, a, d}, {d, b, v}}, old[2] = {t0, t1}, src[2] = {-1, -1};
    double amin_old = fmin(tri_min_angle(r, r->tri + 3 * (size_t)t0), tri_min_angle(r, r->tri + 3 * (size_t)t1));
    if (fmin(tri_min_angle(r, nw[0]), tri_min_angle(r, nw[1])) < fmin(thin, amin_old)) continue;
    r->all_edges = 1;
    int ok = check(r, old, 2, nw, 2, src);
    r->all_edges = 0;
    if (!ok) {
      r->refused++;
      continue;
    }
    kill_tri(r, t0);
    kill_tri(r, t1);
    if (add_tri(r, v, a, d) < 0 || add_tri(r, d, b, v) < 0) return r->oom = 1, 0;
    return 1;
  }
  return 0;
}

/* a tip v of valence 3 whose tetrahedron is below the goal and which neither its removal nor a
 * flip can change (the reference surface reaches beyond the base triangle: the tip is real): one
 * link vertex a of valence >= 5 collapsed into v, so that v keeps its place on the reference and
 * takes a's other neighbours (valence >= 4: no longer a tip) */
static int tip_collapse(struct rm *r, int v)
{
  int l[3];
  if (r->vt[v].n != 3 || ring(r, v, l, 3) != 3) return 0;
  for (int i = 0; i < 3; i++)
    if (valence(r, l[i]) >= 5 && do_collapse(r, l[i], v, 2)) return 1;
  return 0;
}

/* The smallest dihedral angle of the ears on the edges of triangles tr[0..n): for each edge, the
 * tetrahedron of its two faces (the other one among tr, else a live triangle not in skip) when
 * the edge is convex and the ear not flat (largest angle within 180 - goal: flat ones the mesher
 * fills with interior points); 180 when there is none */
static double ears_min(const struct rm *r, int (*tr)[3], int n, const int *skip, int nskip, double goal)
{
  double m = 180;
  for (int i = 0; i < n; i++)
    for (int e = 0; e < 3; e++) {
      int u = tr[i][e], w = tr[i][(e + 1) % 3], c = tr[i][(e + 2) % 3], d = -1;
      for (int j = 0; j < n && d < 0; j++)
        for (int k = 0; k < 3; k++)
          if (j != i && tr[j][k] == w && tr[j][(k + 1) % 3] == u) d = tr[j][(k + 2) % 3];
      if (d < 0) {
        int nb = tri_on_edge(r, w, u, skip, nskip);
        if (nb < 0) continue;
        const int *t = r->tri + 3 * (size_t)nb;
        d = t[0] != u && t[0] != w ? t[0] : t[1] != u && t[1] != w ? t[1] : t[2];
      }
      if (d == c) continue;
      double nrm[3], x[3];
      tri_normal(r->xyz, tr[i], nrm);
      sub(r->xyz + 3 * (size_t)d, r->xyz + 3 * (size_t)u, x);
      if (dot(nrm, x) >= 0) continue; /* concave or flat */
      double mx, mn = geom_tet_min_dihedral(r->xyz + 3 * (size_t)u, r->xyz + 3 * (size_t)w,
                                            r->xyz + 3 * (size_t)c, r->xyz + 3 * (size_t)d, &mx);
      if (mx <= 180 - goal) m = fmin(m, mn);
    }
  return m;
}

/* a tip v of valence 3 whose tetrahedron is below the goal and which no removal, flip or collapse
 * changes: v moved along the reference towards its link's centroid (a quarter, half or three
 * quarters of the way, projected back), so that it stands over its base instead of beside an
 * edge of it (a low tip is a sliver); the move whose tetrahedron is the best kept when that
 * beats the tip's now by half a degree, stays within [0, 180 - goal] at its largest, and
 * check() allows it */
static int tip_move(struct rm *r, int v, double goal)
{
  int l[3];
  const struct ivec *iv = &r->vt[v];
  if (iv->n != 3 || ring(r, v, l, 3) != 3) return 0;
  double mx, q0 = tip_quality(r, v, &mx), cen[3], best = q0 + 0.5, bq[3];
  int found = 0;
  for (int k = 0; k < 3; k++)
    cen[k] = (r->xyz[3 * (size_t)l[0] + k] + r->xyz[3 * (size_t)l[1] + k] + r->xyz[3 * (size_t)l[2] + k]) / 3;
  const double *p = r->xyz + 3 * (size_t)v;
  for (int j = 1; j <= 3; j++) {
    double t[3], q[3];
    for (int k = 0; k < 3; k++) t[k] = p[k] + 0.25 * j * (cen[k] - p[k]);
    project(r, t, q);
    double m = geom_tet_min_dihedral(q, r->xyz + 3 * (size_t)l[0], r->xyz + 3 * (size_t)l[1],
                                     r->xyz + 3 * (size_t)l[2], &mx);
    if (m > best && mx <= 180 - goal) {
      best = m;
      memcpy(bq, q, sizeof bq);
      found = 1;
    }
  }
  if (!found) return 0;
  set_scratch(r, bq);
  int old[3], nw[3][3], src[3];
  fan_to_scratch(r, v, old, nw, src);
  if (!check(r, old, 3, nw, 3, src)) {
    r->refused++;
    return 0;
  }
  memcpy(r->xyz + 3 * (size_t)v, bq, 3 * sizeof(double));
  for (int i = 0; i < iv->n; i++) moved(r, iv->p[i]);
  return 1;
}

/* an ear (a b c d) below the goal that no flip cuts (a real ridge: the distance check refuses
 * cutting it): its apex c (then d) moved along the reference towards the point over a-b's
 * midpoint at the height of an equilateral triangle's apex, in c's direction from the edge (half
 * or all of the way, projected back), so that the ear's two faces stand over a-b; kept when the
 * worst ear of c's fan (ears_min before and after) rises by half a degree, the fan's worst angle
 * stays above min(its old one, thin), and check() allows it */
static int ear_move(struct rm *r, int a, int b, int c, int d, double goal)
{
  for (int side = 0; side < 2; side++) {
    int v = side ? d : c;
    const struct ivec *iv = &r->vt[v];
    if (iv->n > MAXNEW || iv->n < 3) continue;
    const double *pa = r->xyz + 3 * (size_t)a, *pb = r->xyz + 3 * (size_t)b, *pv = r->xyz + 3 * (size_t)v;
    double m[3], e[3], u[3], le = 0, ue = 0, lu = 0;
    for (int k = 0; k < 3; k++) {
      m[k] = 0.5 * (pa[k] + pb[k]);
      e[k] = pb[k] - pa[k];
      u[k] = pv[k] - m[k];
      le += e[k] * e[k];
      ue += u[k] * e[k];
    }
    for (int k = 0; k < 3; k++) {
      u[k] -= ue / le * e[k];
      lu += u[k] * u[k];
    }
    if (!(lu > 0)) continue;
    int old[MAXNEW], ot[MAXNEW][3], nw[MAXNEW][3], src[MAXNEW], nn = fan_to_scratch(r, v, old, nw, src);
    double amin_old = 180;
    for (int i = 0; i < nn; i++) {
      memcpy(ot[i], r->tri + 3 * (size_t)old[i], sizeof ot[i]);
      amin_old = fmin(amin_old, tri_min_angle(r, ot[i]));
    }
    double before = ears_min(r, ot, nn, old, nn, goal), best = before + 0.5, bq[3];
    int found = 0;
    for (int j = 1; j <= 2; j++) {
      double t[3], q[3];
      for (int k = 0; k < 3; k++) t[k] = pv[k] + 0.5 * j * (m[k] + 0.866 * sqrt(le / lu) * u[k] - pv[k]);
      project(r, t, q);
      set_scratch(r, q);
      double amin_new = 180;
      for (int i = 0; i < nn; i++) amin_new = fmin(amin_new, tri_min_angle(r, nw[i]));
      if (amin_new < fmin(amin_old, r->thin)) continue;
      double after = ears_min(r, nw, nn, old, nn, goal);
      if (after > best) {
        best = after;
        memcpy(bq, q, sizeof bq);
        found = 1;
      }
    }
    if (!found) continue;
    set_scratch(r, bq);
    if (!check(r, old, nn, nw, nn, src)) {
      r->refused++;
      continue;
    }
    memcpy(r->xyz + 3 * (size_t)v, bq, 3 * sizeof(double));
    for (int i = 0; i < iv->n; i++) moved(r, iv->p[i]);
    return 1;
  }
  return 0;
}

/* The cleanup after the passes, with the distance bound tol_clean (>= max_dist): every tip (a
 * vertex of valence 3) whose forced tetrahedron leaves [goal, 180 - goal] is removed, or else
 * raised to valence 4 by a flip (with r->reshape, else collapsed into, flipped above the goal or
 * moved: tip_collapse, tip_flip, tip_move); every folded ear below the goal is cut (with
 * r->reshape, else its apex moved: ear_move); then every triangle whose smallest angle is below thin degrees
 * gets the flips of its edges that raise the pair's worst angle (longest edge first), else the
 * half-edge collapses of its shortest edge that raise the fan's worst angle; rounds until
 * nothing changes (at most `rounds`). Every operation passes check() (with tol_clean), so
 * remesh.h's guarantees hold with that bound. Returns the operations applied. */
static long cleanup(struct rm *r, double thin, double goal, double tol_clean, int rounds,
                    struct remesh_stats *s)
{
  long total = 0;
  double tol = r->tol;
  r->tol = tol_clean;
  r->clean = 1;
  r->thin = thin;
  r->goal = goal;
  for (int round = 0; round < rounds && !r->oom; round++) {
    long n = 0;
    for (int v = 0; v < r->nv; v++) {
      if (r->vdead[v] || r->vt[v].n != 3) continue;
      double mx, mn = tip_quality(r, v, &mx);
      if (mn >= goal && mx <= 180 - goal) continue;
      if (do_remove3(r, v, thin) || tip_flip(r, v, thin) ||
          (r->reshape && (tip_collapse(r, v) || (goal < thin && tip_flip(r, v, goal)) || tip_move(r, v, goal)))) {
        s->tips_removed++;
        n++;
      }
    }
    /* ears: the tetrahedron (a b c d) on a convex edge a-b, whose two faces (a b c) and
     * (b a d) are then two of its own; a mesher that keeps the surface often makes exactly that
     * tetrahedron, with four surface vertices nothing may move. Below the goal, the edge is
     * flipped to c-d: the ear is cut off the volume (the distance check bounds how much) */
    int nt = r->nt;
    for (int t = 0; t < nt && !r->oom; t++) {
      if (r->tdead[t]) continue;
      for (int e = 0; e < 3 && !r->tdead[t]; e++) {
        int a = r->tri[3 * (size_t)t + e], b = r->tri[3 * (size_t)t + (e + 1) % 3], t0, t1, c, d;
        if (a > b || !edge_tris(r, a, b, &t0, &t1, &c, &d) || c == d) continue;
        double nrm[3], w[3];
        tri_normal(r->xyz, r->tri + 3 * (size_t)t0, nrm);
        sub(r->xyz + 3 * (size_t)d, r->xyz + 3 * (size_t)a, w);
        if (dot(nrm, w) >= 0) continue; /* concave or flat: the ear lies outside */
        double mx, mn = geom_tet_min_dihedral(r->xyz + 3 * (size_t)a, r->xyz + 3 * (size_t)b,
                                              r->xyz + 3 * (size_t)c, r->xyz + 3 * (size_t)d, &mx);
        /* a flat ear (the fold at a-b near 180 degrees, every smooth patch has them) is one the
         * mesher fills with interior points instead: only a folded one below the goal is cut */
        if (mn >= goal || mx > 180 - goal) continue;
        if (do_flip(r, a, b, 2) || (r->reshape && ear_move(r, a, b, c, d, goal))) {
          s->ears_cut++;
          n++;
        }
      }
    }
    nt = r->nt;
    for (int t = 0; t < nt && !r->oom; t++) {
      if (r->tdead[t]) continue;
      const int *f = r->tri + 3 * (size_t)t;
      if (tri_min_angle(r, f) >= thin) continue;
      int v3[3] = {f[0], f[1], f[2]}, ord[3] = {0, 1, 2};
      double len[3];
      for (int e = 0; e < 3; e++)
        len[e] = dist2(r->xyz + 3 * (size_t)v3[e], r->xyz + 3 * (size_t)v3[(e + 1) % 3]);
      for (int i = 0; i < 3; i++) /* edges by length, longest first */
        for (int j = i + 1; j < 3; j++)
          if (len[ord[j]] > len[ord[i]]) {
            int x = ord[i];
            ord[i] = ord[j];
            ord[j] = x;
          }
      int done = 0;
      for (int i = 0; i < 3 && !done; i++) {
        int e = ord[i];
        done = do_flip(r, v3[e], v3[(e + 1) % 3], 1);
        if (done) s->flips++;
      }
      int e = ord[2];
      if (!done && (do_collapse(r, v3[e], v3[(e + 1) % 3], 1) || do_collapse(r, v3[(e + 1) % 3], v3[e], 1))) {
        done = 1;
        s->collapses++;
      }
      if (done) n++;
    }
    total += n;
    grid_rebuild(r);
    if (!n) break;
  }
  r->tol = tol;
  r->clean = 0;
  s->cleanups = total;
  return total;
}

/* ---- driver ---- */

struct edge {
  int a, b;
};

static int collect_edges(const struct rm *r, struct edge **out, int *n)
{
  int cap = 3 * r->nt / 2 + 16, k = 0;
  struct edge *e = malloc((size_t)cap * sizeof *e);
  if (!e) return TP_ENOMEM;
  for (int t = 0; t < r->nt; t++) {
    if (r->tdead[t]) continue;
    for (int j = 0; j < 3; j++) {
      int a = r->tri[3 * (size_t)t + j], b = r->tri[3 * (size_t)t + (j + 1) % 3];
      if (a < b) {
        if (k == cap) {
          cap *= 2;
          struct edge *x = realloc(e, (size_t)cap * sizeof *e);
          if (!x) {
            free(e);
            return TP_ENOMEM;
          }
          e = x;
        }
        e[k].a = a;
        e[k].b = b;
        k++;
      }
    }
  }
  *out = e;
  *n = k;
  return 0;
}

static void rm_free(struct rm *r)
{
  free(r->xyz);
  free(r->tri);
  free(r->tdead);
  free(r->tbox);
  free(r->stamp);
  free(r->cand);
  free(r->tver);
  free(r->ostamp);
  free(r->cbox);
  free(r->vdead);
  if (r->vt)
    for (int v = 0; v < r->cap_v; v++) free(r->vt[v].p);
  free(r->vt);
  if (r->cell) {
    size_t nc = (size_t)r->n[0] * r->n[1] * r->n[2];
    for (size_t c = 0; c < nc; c++) free(r->cell[c].p);
  }
  free(r->cell);
  sloc_free(r->loc);
  free(r->samp);
  free(r->sstart);
  free(r->shint);
  free(r->sver);
}

/* One sample p of the reference: pass 0 counts it in its cell (sstart[c + 1]), pass 1 stores it
 * at its cell's next slot (sstart[c], advanced) */
static void put_sample(struct rm *r, int pass, const double *p)
{
  size_t c = (size_t)cell_idx(r, p[0], 0) +
             (size_t)r->n[0] * ((size_t)cell_idx(r, p[1], 1) + (size_t)r->n[1] * cell_idx(r, p[2], 2));
  if (pass == 0) r->sstart[c + 1]++;
  else memcpy(r->samp + 3 * (size_t)r->sstart[c]++, p, 3 * sizeof(double));
}

/* The reference's samples in one order (vertices, then per triangle its centroid and the
 * midpoints of the edges it runs low -> high), each through put_sample */
static void ref_samples(struct rm *r, int pass)
{
  const struct surface *ref = r->ref;
  for (int v = 0; v < ref->nv; v++) put_sample(r, pass, ref->xyz + 3 * (size_t)v);
  for (int t = 0; t < ref->nt; t++) {
    const int *f = ref->tri + 3 * (size_t)t;
    double p[3];
    for (int k = 0; k < 3; k++)
      p[k] = (ref->xyz[3 * (size_t)f[0] + k] + ref->xyz[3 * (size_t)f[1] + k] + ref->xyz[3 * (size_t)f[2] + k]) / 3;
    put_sample(r, pass, p);
    for (int e = 0; e < 3; e++)
      if (f[e] < f[(e + 1) % 3]) {
        for (int k = 0; k < 3; k++) p[k] = 0.5 * (ref->xyz[3 * (size_t)f[e] + k] + ref->xyz[3 * (size_t)f[(e + 1) % 3] + k]);
        put_sample(r, pass, p);
      }
  }
}

static int rm_init(struct rm *r, const struct surface *ref, const struct remesh_opts *o)
{
  memset(r, 0, sizeof *r);
  r->ref = ref;
  r->L = o->edge;
  r->tol = o->max_dist;
  r->fold_c = o->min_fold > 0 ? -cos(fmin(o->min_fold, 180) * M_PI / 180) : -2;
  r->reshape = o->reshape;
  r->cap_v = 2 * ref->nv + 16;
  r->cap_t = 2 * ref->nt + 16;
  r->xyz = malloc(3 * (size_t)r->cap_v * sizeof(double));
  r->vdead = calloc((size_t)r->cap_v, 1);
  r->vt = calloc((size_t)r->cap_v, sizeof *r->vt);
  r->tri = malloc(3 * (size_t)r->cap_t * sizeof(int));
  r->tdead = calloc((size_t)r->cap_t, 1);
  r->tbox = malloc(6 * (size_t)r->cap_t * sizeof(double));
  r->stamp = calloc((size_t)r->cap_t, sizeof(int));
  r->tver = calloc((size_t)r->cap_t, sizeof(int));
  r->ostamp = calloc((size_t)r->cap_t, sizeof(int));
  if (!r->xyz || !r->vdead || !r->vt || !r->tri || !r->tdead || !r->tbox || !r->stamp || !r->tver ||
      !r->ostamp)
    return TP_ENOMEM;
  memcpy(r->xyz, ref->xyz, 3 * (size_t)ref->nv * sizeof(double));
  r->nv = ref->nv;
  int rc = sloc_new(ref, &r->loc);
  if (rc) return rc;
  /* grid over the reference's box, grown by L and tol */
  double lo[3] = {DBL_MAX, DBL_MAX, DBL_MAX}, hi[3] = {-DBL_MAX, -DBL_MAX, -DBL_MAX};
  for (int v = 0; v < ref->nv; v++)
    for (int k = 0; k < 3; k++) {
      lo[k] = fmin(lo[k], ref->xyz[3 * (size_t)v + k]);
      hi[k] = fmax(hi[k], ref->xyz[3 * (size_t)v + k]);
    }
  r->h = fmax(1.5 * r->L, 2 * r->tol);
  for (;;) {
    double c = 1;
    for (int k = 0; k < 3; k++) c *= floor((hi[k] - lo[k] + 2 * r->h) / r->h) + 1;
    if (c <= 2.0 * ref->nt + 1024) break;
    r->h *= 1.25;
  }
  for (int k = 0; k < 3; k++) {
    r->lo[k] = lo[k] - r->h;
    r->n[k] = (int)floor((hi[k] - lo[k] + 2 * r->h) / r->h) + 1;
  }
  size_t nc = (size_t)r->n[0] * r->n[1] * r->n[2];
  r->cell = calloc(nc, sizeof *r->cell);
  if (!r->cell) return TP_ENOMEM;
  for (int t = 0; t < ref->nt; t++) {
    memcpy(r->tri + 3 * (size_t)t, ref->tri + 3 * (size_t)t, 3 * sizeof(int));
    for (int k = 0; k < 3; k++)
      if (iv_push(&r->vt[ref->tri[3 * (size_t)t + k]], t)) return TP_ENOMEM;
  }
  r->nt = ref->nt;
  grid_rebuild(r);
  if (r->oom) return TP_ENOMEM;
  /* reference samples: vertices, centroids and edge midpoints (each edge from the triangle that
   * runs it low -> high index), what sloc_hausdorff samples, stored cell by cell (check() reads
   * a cell's samples in a row) */
  r->nsamp = ref->nv + ref->nt;
  for (int t = 0; t < ref->nt; t++)
    for (int k = 0; k < 3; k++) r->nsamp += ref->tri[3 * (size_t)t + k] < ref->tri[3 * (size_t)t + (k + 1) % 3];
  r->samp = malloc(3 * (size_t)r->nsamp * sizeof(double));
  r->sstart = calloc(nc + 1, sizeof(int));
  r->shint = malloc((size_t)r->nsamp * sizeof(int));
  r->sver = calloc((size_t)r->nsamp, sizeof(int));
  if (!r->samp || !r->sstart || !r->shint || !r->sver) return TP_ENOMEM;
  for (int i = 0; i < r->nsamp; i++) r->shint[i] = -1;
  for (int pass = 0; pass < 2; pass++) {
    ref_samples(r, pass);
    if (pass == 0)
      for (size_t c = 0; c < nc; c++) r->sstart[c + 1] += r->sstart[c];
  }
  for (size_t c = nc; c > 0; c--) r->sstart[c] = r->sstart[c - 1];
  r->sstart[0] = 0;
  return 0;
}

/* ---- the fold measure ---- */

struct dedge {
  int lo, hi, t, fwd; /* undirected key, triangle, whether the triangle runs lo -> hi */
};

static int dedge_cmp(const void *x, const void *y)
{
  const struct dedge *a = x, *b = y;
  if (a->lo != b->lo) return a->lo < b->lo ? -1 : 1;
  if (a->hi != b->hi) return a->hi < b->hi ? -1 : 1;
  return (a->t > b->t) - (a->t < b->t);
}

double remesh_min_fold_angle(const struct surface *s)
{
  if (s->nt <= 0) return 180;
  size_t ne = 3 * (size_t)s->nt;
  struct dedge *e = malloc(ne * sizeof *e);
  if (!e) return -1;
  for (int t = 0; t < s->nt; t++)
    for (int k = 0; k < 3; k++) {
      int a = s->tri[3 * (size_t)t + k], b = s->tri[3 * (size_t)t + (k + 1) % 3];
      struct dedge *d = &e[3 * (size_t)t + k];
      d->lo = a < b ? a : b;
      d->hi = a < b ? b : a;
      d->t = t;
      d->fwd = a < b;
    }
  qsort(e, ne, sizeof *e, dedge_cmp);
  double cmin = 1;
  for (size_t i = 0; i < ne; i += 2) {
    if (i + 1 >= ne || e[i + 1].lo != e[i].lo || e[i + 1].hi != e[i].hi ||
        (i + 2 < ne && e[i + 2].lo == e[i].lo && e[i + 2].hi == e[i].hi) || e[i].fwd == e[i + 1].fwd) {
      free(e);
      return -1;
    }
    double n[3], m[3];
    tri_normal(s->xyz, s->tri + 3 * (size_t)e[i].t, n);
    tri_normal(s->xyz, s->tri + 3 * (size_t)e[i + 1].t, m);
    double d = sqrt(dot(n, n) * dot(m, m));
    if (!(d > 0)) {
      free(e);
      return -1;
    }
    cmin = fmin(cmin, dot(n, m) / d);
  }
  free(e);
  return 180 - acos(fmax(-1, fmin(1, cmin))) * 180 / M_PI;
}

int remesh_surface(const struct surface *ref, const struct remesh_opts *o, struct surface *out,
                   struct remesh_stats *st, char *err, size_t errlen)
{
  struct rm r;
  struct remesh_stats s;
  struct edge *e = NULL;
  int *map = NULL, rc;
  memset(&s, 0, sizeof s);
  memset(out, 0, sizeof *out);
  if (!(o->edge > 0) || !(o->max_dist > 0) || o->passes < 0 || ref->nt <= 0) {
    return tp_fail(err, errlen, TP_EINVAL, "remesh: edge length and distance bound must be positive");
  }
  s.nt_in = ref->nt;
  s.min_fold_in = remesh_min_fold_angle(ref);
  rc = rm_init(&r, ref, o);
  if (rc) goto fail;
  double hi2 = (4.0 / 3 * r.L) * (4.0 / 3 * r.L), lo2 = (4.0 / 5 * r.L) * (4.0 / 5 * r.L);
  for (int pass = 0; pass < o->passes; pass++) {
    int ne;
    /* splits */
    if ((rc = collect_edges(&r, &e, &ne))) goto fail;
    for (int i = 0; i < ne; i++)
      if (!r.vdead[e[i].a] && !r.vdead[e[i].b] &&
          dist2(r.xyz + 3 * (size_t)e[i].a, r.xyz + 3 * (size_t)e[i].b) > hi2)
        s.splits += do_split(&r, e[i].a, e[i].b);
    free(e);
    e = NULL;
    /* collapses */
    if ((rc = collect_edges(&r, &e, &ne))) goto fail;
    for (int i = 0; i < ne; i++)
      if (!r.vdead[e[i].a] && !r.vdead[e[i].b] &&
          dist2(r.xyz + 3 * (size_t)e[i].a, r.xyz + 3 * (size_t)e[i].b) < lo2)
        s.collapses += do_collapse(&r, e[i].a, e[i].b, 0);
    free(e);
    e = NULL;
    /* flips */
    if ((rc = collect_edges(&r, &e, &ne))) goto fail;
    for (int i = 0; i < ne; i++)
      if (!r.vdead[e[i].a] && !r.vdead[e[i].b]) s.flips += do_flip(&r, e[i].a, e[i].b, 0);
    free(e);
    e = NULL;
    /* tangential smoothing */
    for (int v = 0; v < r.nv; v++)
      if (!r.vdead[v] && r.vt[v].n > 0) s.moves += do_smooth(&r, v);
    if (r.oom) {
      rc = TP_ENOMEM;
      goto fail;
    }
    grid_rebuild(&r);
    if (o->progress) o->progress(o->progress_ctx, (double)(pass + 1) / o->passes);
  }
  if (o->thin > 0) cleanup(&r, o->thin, o->tip_goal, fmax(o->max_dist, o->clean_dist), 4, &s);
  if (r.oom) {
    rc = TP_ENOMEM;
    goto fail;
  }
  /* compact */
  map = malloc((size_t)r.nv * sizeof(int));
  if (!map) {
    rc = TP_ENOMEM;
    goto fail;
  }
  int nv = 0, nt = 0;
  for (int v = 0; v < r.nv; v++) map[v] = (!r.vdead[v] && r.vt[v].n > 0) ? nv++ : -1;
  for (int t = 0; t < r.nt; t++) nt += !r.tdead[t];
  out->xyz = malloc(3 * (size_t)nv * sizeof(double) + 1);
  out->tri = malloc(3 * (size_t)nt * sizeof(int) + 1);
  if (!out->xyz || !out->tri) {
    rc = TP_ENOMEM;
    goto fail;
  }
  for (int v = 0; v < r.nv; v++)
    if (map[v] >= 0) memcpy(out->xyz + 3 * (size_t)map[v], r.xyz + 3 * (size_t)v, 3 * sizeof(double));
  s.min_angle = 180;
  int k = 0;
  for (int t = 0; t < r.nt; t++) {
    if (r.tdead[t]) continue;
    for (int j = 0; j < 3; j++) out->tri[3 * (size_t)k + j] = map[r.tri[3 * (size_t)t + j]];
    s.min_angle = fmin(s.min_angle, tri_min_angle(&r, r.tri + 3 * (size_t)t));
    k++;
  }
  out->nv = nv;
  out->nt = nt;
  s.nt_out = nt;
  s.refused = r.refused;
  s.min_fold = remesh_min_fold_angle(out);
  /* the distance kept, for the report: Hausdorff both ways, and the mean from the result */
  double d_out, d_ref;
  long n_out, n_ref;
  if ((rc = sloc_hausdorff1_count(out, ref, &d_out, &n_out)) ||
      (rc = sloc_hausdorff1_count(ref, out, &d_ref, &n_ref)))
    goto fail;
  s.dist_max = fmax(d_out, d_ref); /* sloc_hausdorff(out, ref) */
  s.dist_measured = n_out + n_ref;
  double wsum = 0, dsum = 0, tb = fmax(o->max_dist, o->clean_dist);
  for (int t = 0; t < nt; t++) {
    const int *f = out->tri + 3 * (size_t)t;
    const double *P[3] = {out->xyz + 3 * (size_t)f[0], out->xyz + 3 * (size_t)f[1], out->xyz + 3 * (size_t)f[2]};
    double u[3], w[3], n[3], q[3], dt = 0;
    sub(P[1], P[0], u);
    sub(P[2], P[0], w);
    cross(u, w, n);
    double area = 0.5 * sqrt(dot(n, n));
    for (int j = 0; j < 4; j++) {
      for (int k = 0; k < 3; k++)
        q[k] = j < 3 ? 0.5 * (P[j][k] + P[(j + 1) % 3][k]) : (P[0][k] + P[1][k] + P[2][k]) / 3;
      /* the operations kept q within tb (a small search); the bounds only shorten it */
      double dd = sloc_closest_within(r.loc, q, tb, NULL, NULL);
      if (dd == HUGE_VAL) dd = sloc_closest_within(r.loc, q, r.L, NULL, NULL);
      dt += dd < HUGE_VAL ? dd : sloc_closest(r.loc, q, NULL, NULL);
    }
    dsum += area * dt / 4;
    wsum += area;
  }
  s.dist_mean = wsum > 0 ? dsum / wsum : 0;
  if (st) *st = s;
  free(map);
  rm_free(&r);
  return 0;
fail:
  if (rc == TP_ENOMEM) tp_fail(err, errlen, rc, "remesh: out of memory");
  free(e);
  free(map);
  rm_free(&r);
  surface_free(out);
  return rc;
}
