/* cst: the mesher's state and its shared queries (see cst.h).
 *
 * DESIGN. Subfaces live in an array with an open-addressing hash: sorted vertex pair -> its two
 * subfaces (who shares this edge, to split both when it is split; a subface is found through any
 * of its edges). A subface or an edge is looked up in the triangulation by a breadth-first search
 * of one endpoint's star. */
#include "cst.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "tp_err.h"

#define D (&c->d)

static uint32_t h3(int a, int b, int e)
{
  return (uint32_t)a * 0x9E3779B1u ^ (uint32_t)b * 0x85EBCA77u ^ (uint32_t)e * 0xC2B2AE3Du;
}

/* ---- the edge hash (vertex pair -> its two subfaces; also the subface lookup) ----
 * An entry holds the two subfaces of one surface edge as codes id << 2 | k (the edge is
 * (v[k], v[k+1]) of subface id), 8 bytes: the key, the sorted vertex pair, is read from the
 * subface itself. An entry with neither is empty; entries hold live subfaces only (cst_sub_kill
 * takes a dead one off its edges and deletes an entry left with none). */

void cst_ekey(const struct cst *c, const struct cst_eent *e, int *a, int *b)
{
  int code = e->s0 >= 0 ? e->s0 : e->s1, k = code & 3;
  const int *v = c->sf[code >> 2].v;
  int x = v[k], y = v[k == 2 ? 0 : k + 1];
  *a = x < y ? x : y;
  *b = x < y ? y : x;
}
static inline int eempty(const struct cst_eent *e) { return e->s0 < 0 && e->s1 < 0; }

/* the entry of edge (a, b) or where it would go (an empty one); a < b */
static struct cst_eent *eh_probe(const struct cst *c, int a, int b)
{
  uint32_t m = (uint32_t)c->ehcap - 1, h = h3(a, b, 7) & m;
  for (;; h = (h + 1) & m) {
    struct cst_eent *e = c->eh + h;
    if (eempty(e)) return e;
    int x, y;
    cst_ekey(c, e, &x, &y);
    if (x == a && y == b) return e;
  }
}

static int eh_rehash(struct cst *c, int cap)
{
  struct cst_eent *old = c->eh;
  int oldcap = c->ehcap;
  c->eh = malloc((size_t)cap * sizeof *c->eh);
  if (!c->eh) {
    c->eh = old;
    return TP_ENOMEM;
  }
  for (int i = 0; i < cap; i++) c->eh[i].s0 = c->eh[i].s1 = -1;
  c->ehcap = cap;
  c->ehn = 0;
  for (int i = 0; i < oldcap; i++)
    if (!eempty(old + i)) {
      int a, b;
      cst_ekey(c, old + i, &a, &b);
      *eh_probe(c, a, b) = old[i];
      c->ehn++;
    }
  free(old);
  return 0;
}
/* the entry of edge (a, b); with create, a new empty one if there is none (the caller fills
 * it at once); NULL if none (or out of memory) */
struct cst_eent *cst_eh_get(struct cst *c, int a, int b, int create)
{
  if (a > b) {
    int t = a;
    a = b;
    b = t;
  }
  /* load at most 1/2 while the input triangles go in (merge_facets walks the table in its
   * order), 3/4 afterwards (the entries of edges no subface holds any more are deleted) */
  if (create && (c->eh_dense ? 4 * (c->ehn + 1) > 3 * c->ehcap : 2 * (c->ehn + 1) > c->ehcap) &&
      eh_rehash(c, c->ehcap ? 2 * c->ehcap : 1024))
    return NULL;
  if (!c->ehcap) return NULL;
  struct cst_eent *e = eh_probe(c, a, b);
  if (!eempty(e)) return e;
  if (!create) return NULL;
  c->ehn++;
  return e;
}

/* deletes the (now empty) entry e (linear probing: the entries after it that would no longer
 * be found move back into the gap) */
static void eh_del(struct cst *c, struct cst_eent *e)
{
  uint32_t m = (uint32_t)c->ehcap - 1, i = (uint32_t)(e - c->eh), j = i;
  for (;;) {
    j = (j + 1) & m;
    if (eempty(c->eh + j)) break;
    int a, b;
    cst_ekey(c, c->eh + j, &a, &b);
    uint32_t k = h3(a, b, 7) & m; /* where entry j's probe starts */
    if (i <= j ? (i < k && k <= j) : (i < k || k <= j)) continue; /* still found from k */
    c->eh[i] = c->eh[j];
    i = j;
  }
  c->eh[i].s0 = c->eh[i].s1 = -1;
  c->ehn--;
}

/* the live subface with vertices {a, b, e}: one of the two on edge (a, b); -1 if none */
int cst_sub_lookup(const struct cst *c, int a, int b, int e)
{
  if (!c->ehcap) return -1;
  if (a > b) {
    int t = a;
    a = b;
    b = t;
  }
  const struct cst_eent *en = eh_probe(c, a, b);
  int s2[2] = {CST_ES(en->s0), CST_ES(en->s1)};
  for (int k = 0; k < 2; k++) {
    if (s2[k] < 0) continue;
    const int *v = c->sf[s2[k]].v;
    if (v[0] == e || v[1] == e || v[2] == e) return s2[k];
  }
  return -1;
}

/* a new subface (a,b,e) in outward order; queued for checking */
int cst_sub_add(struct cst *c, int a, int b, int e, int f)
{
  if (dt3__grow((void **)&c->sf, &c->sfcap, c->nsf + 1, sizeof *c->sf)) return TP_ENOMEM;
  int id = c->nsf++;
  c->sf[id] = (struct cst_sub){{a, b, e}, f};
  if (!c->loading) {
    if (dt3__grow((void **)&c->fl, &c->flcap, c->nfl + 1, sizeof(int))) return TP_ENOMEM;
    c->fl[c->nfl++] = id;
  }
  int v[3] = {a, b, e};
  for (int k = 0; k < 3; k++) {
    struct cst_eent *en = cst_eh_get(c, v[k], v[(k + 1) % 3], 1);
    if (!en) return TP_ENOMEM;
    if (en->s0 < 0) en->s0 = id << 2 | k;
    else if (en->s1 < 0) en->s1 = id << 2 | k;
    else return TP_ESURFACE; /* a third triangle on one edge */
  }
  if (c->loading) return 0; /* input triangle id: queued implicitly (qinit) */
  if (dt3__grow((void **)&c->queue, &c->qcap, c->nq + 1, sizeof(int))) return TP_ENOMEM;
  c->queue[c->nq++] = id;
  return 0;
}

void cst_sub_kill(struct cst *c, int id)
{
  struct cst_sub *s = c->sf + id;
  s->f = -1;
  for (int k = 0; k < 3; k++) {
    struct cst_eent *en = cst_eh_get(c, s->v[k], s->v[(k + 1) % 3], 0);
    if (!en) continue;
    if (CST_ES(en->s0) == id) en->s0 = -1;
    if (CST_ES(en->s1) == id) en->s1 = -1;
    if (eempty(en)) eh_del(c, en);
  }
}

int cst_face_is_sub(const struct cst *c, int t, int i)
{
  const int *q = c->d.tt + 8 * (size_t)t;
  if (c->d.ghost >= 0) return q[4 + i] >> 2 == c->d.ghost; /* after drop_outside */
  int v[3], n = 0;
  for (int k = 0; k < 4; k++)
    if (k != i) {
      /* the infinite vertex, or an interior vertex (refinement, improvement): no subface, and
       * no hash probe (the colouring asks this of every face) */
      if (q[k] < 0 || (q[k] < c->bndcap && !c->bnd[q[k]])) return 0;
      v[n++] = q[k];
    }
  return cst_sub_lookup(c, v[0], v[1], v[2]) >= 0;
}

/* ---- searches in the triangulation ---- */

/* the star of vertex v (live tets holding it), in breadth-first order from dt3_vertex_tet(v),
 * into c->tmp; returns its size or -1 */
int cst_star(struct cst *c, int v)
{
  struct dt3 *d = D;
  int t0 = dt3_vertex_tet(d, v);
  if (t0 < 0) return -1;
  uint32_t st = dt3_new_stamp(d);
  int n = 0;
  if (dt3__grow((void **)&c->tmp, &c->tmpcap, 64, sizeof(int))) return -1;
  c->tmp[n++] = t0;
  d->mark[t0] = st;
  for (int h = 0; h < n; h++) {
    int t = c->tmp[h];
    if (t == d->ghost) continue; /* in the star (v is on the boundary), nothing beyond it */
    for (int i = 0; i < 4; i++) {
      if (TV(t)[i] == v) continue; /* faces holding v */
      int u = TN(t)[i] >> 2;
      if (d->mark[u] == st) continue;
      d->mark[u] = st;
      if (n == c->tmpcap && dt3__grow((void **)&c->tmp, &c->tmpcap, n + 1, sizeof(int))) return -1;
      c->tmp[n++] = u;
    }
  }
  return n;
}

/* a tet holding vertices a, b and (when e >= 0) e, searched in the star of a; -1 if none */
int cst_star_find(struct cst *c, int a, int b, int e)
{
  struct dt3 *d = D;
  int n = cst_star(c, a);
  for (int h = 0; h < n; h++) {
    const int *q = TV(c->tmp[h]);
    int hb = 0, he = e < 0;
    for (int k = 0; k < 4; k++) {
      hb |= q[k] == b;
      he |= q[k] == e;
    }
    if (hb && he) return c->tmp[h];
  }
  return -1;
}

int cst_grow_bnd(struct cst *c, int nv)
{
  if (nv <= c->bndcap) return 0;
  int old = c->bndcap;
  if (dt3__grow((void **)&c->bnd, &c->bndcap, nv, 1)) return TP_ENOMEM;
  memset(c->bnd + old, 0, (size_t)(c->bndcap - old));
  return 0;
}

/* The sliding constraints are kept only for the vertices that have one (Steiner points on the
 * surface), sorted by vertex id: they are made in increasing id order, so this appends. */
static int con_find(const struct cst *c, int v)
{
  int lo = 0, hi = c->ncon;
  while (lo < hi) {
    int mid = (lo + hi) / 2;
    if (c->conv[mid] < v) lo = mid + 1;
    else hi = mid;
  }
  return lo;
}

const double *cst_con(const struct cst *c, int v)
{
  int i = con_find(c, v);
  return i < c->ncon && c->conv[i] == v ? c->cond + 3 * (size_t)i : NULL;
}

int cst_set_con(struct cst *c, int v, int kind, const double dir[3])
{
  double l = sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
  c->bnd[v] = (uint8_t)(l > 0 ? kind : 1);
  if (!(l > 0)) return 0;
  int i = con_find(c, v);
  if (i == c->ncon || c->conv[i] != v) {
    int cap = c->concap;
    if (dt3__grow((void **)&c->conv, &c->concap, c->ncon + 1, sizeof *c->conv)) return TP_ENOMEM;
    if (c->concap != cap) {
      double *p = realloc(c->cond, (size_t)c->concap * 3 * sizeof *p);
      if (!p) {
        c->concap = cap;
        return TP_ENOMEM;
      }
      c->cond = p;
    }
    memmove(c->conv + i + 1, c->conv + i, (size_t)(c->ncon - i) * sizeof *c->conv);
    memmove(c->cond + 3 * (size_t)(i + 1), c->cond + 3 * (size_t)i,
            (size_t)(c->ncon - i) * 3 * sizeof *c->cond);
    c->conv[i] = v;
    c->ncon++;
  }
  for (int k = 0; k < 3; k++) c->cond[3 * (size_t)i + k] = dir[k] / l;
  return 0;
}

int cst_grow_col(struct cst *c)
{
  if (c->colcap >= c->d.tcap) return 0;
  int old = c->colcap;
  int8_t *p = realloc(c->col, (size_t)c->d.tcap);
  if (!p) return TP_ENOMEM;
  /* unknown up to the slots in use; a slot past them gets its colour when it becomes a tet (so
   * the capacity's pages are not touched before they are needed) */
  if (c->d.nt > old) memset(p + old, -1, (size_t)(c->d.nt - old));
  c->col = p;
  c->colcap = c->d.tcap;
  return 0;
}

void cst_free(struct cst *c)
{
  dt3_free(&c->d);
  free(c->sf);
  free(c->eh);
  free(c->queue);
  free(c->bnd);
  free(c->conv);
  free(c->cond);
  free(c->col);
  free(c->tmp);
  free(c->fl);
  free(c->qbit);
  memset(c, 0, sizeof *c);
}
