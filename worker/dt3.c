/* dt3: Bowyer-Watson Delaunay triangulation with an infinite vertex (see dt3.h).
 *
 * DESIGN. Insertion of vertex v: (1) locate by a visibility walk from the last tet (randomised
 * face order, so it cannot cycle); (2) the cavity, the tets whose circumsphere holds v under the
 * perturbed criterion, grown by breadth-first search over adjacency from the located tet (the
 * conflict region of a Delaunay triangulation is connected and star-shaped from v); (3) each
 * boundary face (t, i) of the cavity yields the new tet "t with vertex i replaced by v", which keeps
 * t's positive orientation because v sees the face from t's side; the new tets' other faces are
 * glued pairwise through a small hash on the boundary edge they share. Cavity slots are reused.
 * Conflict of an infinite tet (a,b,c,INF): v beyond the plane abc, or on it and inside the sphere
 * of the finite tet across abc (whose intersection with the plane is the circle of abc), so the
 * hull case uses the same perturbed insphere as its finite neighbour and the two always agree.
 * Insertion order (BRIO, Amenta-Choi-Rote 2003): a random permutation split into rounds of doubling
 * size, each sorted along a Hilbert curve; vertices are renumbered in that order, so neighbouring
 * tets' coordinates are near each other in memory. */
#include "dt3.h"

#include <stdlib.h>
#include <string.h>

#include "pred.h"
#include "tp_err.h"
#include <stdio.h>

#define X(v) (d->xyz + 3 * (size_t)(v))

static uint64_t xrand(uint64_t *s)
{
  uint64_t x = *s;
  x ^= x << 13;
  x ^= x >> 7;
  x ^= x << 17;
  return *s = x;
}

int dt3__grow(void **p, int *cap, int need, size_t elem)
{
  if (need <= *cap) return 0;
  int nc = *cap ? *cap : 16;
  while (nc < need) nc = nc < (1 << 29) ? nc * 2 : nc + (1 << 28);
  void *q = realloc(*p, (size_t)nc * elem);
  if (!q) return TP_ENOMEM;
  *p = q;
  *cap = nc;
  return 0;
}

static int grow_tets(struct dt3 *d, int need)
{
  if (need <= d->tcap) return 0;
  int nc = d->tcap ? d->tcap : 64;
  while (nc < need) nc = nc < (1 << 28) ? nc * 2 : nc + nc / 4;
  /* 64-byte aligned so that no 32-byte tet record straddles two cache lines */
  int *tt = aligned_alloc(64, (size_t)nc * 8 * sizeof *tt);
  if (!tt) return TP_ENOMEM;
  if (d->tt) memcpy(tt, d->tt, (size_t)d->tcap * 8 * sizeof *tt);
  free(d->tt);
  d->tt = tt;
  uint32_t *mk = realloc(d->mark, (size_t)nc * sizeof *mk);
  if (!mk) return TP_ENOMEM;
  memset(mk + d->tcap, 0, (size_t)(nc - d->tcap) * sizeof *mk);
  d->mark = mk;
  d->tcap = nc;
  return 0;
}

static int grow_verts(struct dt3 *d, int need)
{
  if (need <= d->vcap) return 0;
  int nc = d->vcap ? d->vcap : 64;
  while (nc < need) nc = nc < (1 << 28) ? nc * 2 : nc + nc / 4;
  double *x = realloc(d->xyz, (size_t)nc * 3 * sizeof *x);
  if (!x) return TP_ENOMEM;
  d->xyz = x;
  int *v = realloc(d->v2t, (size_t)nc * sizeof *v);
  if (!v) return TP_ENOMEM;
  for (int i = d->vcap; i < nc; i++) v[i] = -1;
  d->v2t = v;
  d->vcap = nc;
  return 0;
}

int dt3_init(struct dt3 *d, int vcap)
{
  memset(d, 0, sizeof *d);
  d->rng = 0x9E3779B97F4A7C15ull;
  d->last = -1;
  if (vcap < 16) vcap = 16;
  if (grow_verts(d, vcap) || grow_tets(d, vcap * 7 + 64)) {
    dt3_free(d);
    return TP_ENOMEM;
  }
  return 0;
}

void dt3_free(struct dt3 *d)
{
  if (!d) return;
  free(d->xyz);
  free(d->tt);
  free(d->scratch);
  free(d->mark);
  free(d->freel);
  free(d->v2t);
  free(d->cav);
  free(d->bnd);
  free(d->hash);
  memset(d, 0, sizeof *d);
}

int dt3_push_vertex(struct dt3 *d, const double p[3])
{
  if (grow_verts(d, d->nv + 1)) return TP_ENOMEM;
  double *q = X(d->nv);
  q[0] = p[0];
  q[1] = p[1];
  q[2] = p[2];
  d->v2t[d->nv] = -1;
  return d->nv++;
}

void dt3_pop_vertex(struct dt3 *d)
{
  if (d->nv > 0) d->nv--;
}

static inline int conflict(const struct dt3 *d, int t, int v)
{
  const int *q = TV(t);
  const double *p = X(v);
  if (q[3] != DT3_INF)
    return pred_insphere_sos(X(q[0]), X(q[1]), X(q[2]), X(q[3]), p, q[0], q[1], q[2], q[3], v) > 0;
  double o = pred_orient3d(X(q[0]), X(q[1]), X(q[2]), p);
  if (o != 0) return o > 0;
  const int *u = TV(TN(t)[3] >> 2);
  return pred_insphere_sos(X(u[0]), X(u[1]), X(u[2]), X(u[3]), p, u[0], u[1], u[2], u[3], v) > 0;
}

int dt3_conflict(const struct dt3 *d, int t, int v) { return conflict(d, t, v); }

int dt3_locate(struct dt3 *d, const double p[3], int hint)
{
  int t = hint;
  if (t < 0 || t >= d->nt || TV(t)[0] == DT3_DEAD) t = d->last;
  if (t < 0 || t >= d->nt || TV(t)[0] == DT3_DEAD)
    for (t = 0; t < d->nt && TV(t)[0] == DT3_DEAD; t++) {
    }
  if (dt3_is_inf(d, t)) t = TN(t)[3] >> 2;
  int prev = -1;
  for (;;) {
    const int *q = TV(t);
    int r = (int)(xrand(&d->rng) & 3), moved = 0;
    for (int k = 0; k < 4; k++) {
      int i = (r + k) & 3, u = TN(t)[i] >> 2;
      if (u == prev) continue;
      const double *w[4] = {X(q[0]), X(q[1]), X(q[2]), X(q[3])};
      w[i] = p;
      if (pred_orient3d(w[0], w[1], w[2], w[3]) < 0) {
        prev = t;
        t = u;
        moved = 1;
        break;
      }
    }
    if (!moved || dt3_is_inf(d, t)) return t;
  }
}

uint32_t dt3_new_stamp(struct dt3 *d)
{
  d->stamp += 2;
  if (d->stamp == 0) { /* wrapped: clear the stamps */
    memset(d->mark, 0, (size_t)d->tcap * sizeof *d->mark);
    d->stamp = 2;
  }
  return d->stamp;
}

int dt3_cavity(struct dt3 *d, int v, int start)
{
  const double *p = X(v);
  if (!dt3_is_inf(d, start)) { /* coincident with a vertex of the containing tet? */
    const int *q = TV(start);
    for (int k = 0; k < 4; k++) {
      const double *w = X(q[k]);
      if (w[0] == p[0] && w[1] == p[1] && w[2] == p[2]) return q[k] + 1;
    }
  }
  const uint32_t in = dt3_new_stamp(d), out = in + 1;
  d->ncav = d->nbnd = 0;
  if (dt3__grow((void **)&d->cav, &d->cavcap, 256, sizeof(int)) ||
      dt3__grow((void **)&d->bnd, &d->bndcap, 512, sizeof(int)))
    return TP_ENOMEM;
  d->cav[d->ncav++] = start;
  d->mark[start] = in;
  for (int h = 0; h < d->ncav; h++) {
    int t = d->cav[h];
    for (int i = 0; i < 4; i++) {
      int u = TN(t)[i] >> 2;
      uint32_t m = d->mark[u];
      if (m == in) continue;
      if (m != out) {
        if (conflict(d, u, v)) {
          if (d->ncav == d->cavcap && dt3__grow((void **)&d->cav, &d->cavcap, d->ncav + 1, sizeof(int)))
            return TP_ENOMEM;
          d->mark[u] = in;
          d->cav[d->ncav++] = u;
          continue;
        }
        d->mark[u] = out;
      }
      if (d->nbnd == d->bndcap && dt3__grow((void **)&d->bnd, &d->bndcap, d->nbnd + 1, sizeof(int)))
        return TP_ENOMEM;
      d->bnd[d->nbnd++] = (t << 2) | i;
    }
  }
  return 0;
}

/* other2[i][k]: the two slots other than i and k */
static const int other2[4][4][2] = {
    {{0, 0}, {2, 3}, {1, 3}, {1, 2}},
    {{2, 3}, {0, 0}, {0, 3}, {0, 2}},
    {{1, 3}, {0, 3}, {0, 0}, {0, 1}},
    {{1, 2}, {0, 2}, {0, 1}, {0, 0}},
};

static int hash_prepare(struct dt3 *d, int n)
{
  int need = 64;
  while (need < 4 * n) need *= 2;
  if (need > d->hcap) {
    free(d->hash);
    d->hash = calloc((size_t)need, sizeof *d->hash);
    d->hcap = need;
    d->hstamp = 0;
    if (!d->hash) {
      d->hcap = 0;
      return TP_ENOMEM;
    }
  }
  if (++d->hstamp == 0) {
    memset(d->hash, 0, (size_t)d->hcap * sizeof *d->hash);
    d->hstamp = 1;
  }
  return 0;
}

int dt3_commit(struct dt3 *d, int v)
{
  int nb = d->nbnd, nc = d->ncav;
  /* slots: the cavity's, then free ones, then new */
  int extra = nb - nc;
  if (extra > 0) {
    int fromfree = extra < d->nfree ? extra : d->nfree;
    int fresh = extra - fromfree;
    if (grow_tets(d, d->nt + fresh)) return TP_ENOMEM;
  }
  if (hash_prepare(d, nb)) return TP_ENOMEM;
  /* the boundary faces' data, read before any slot is overwritten */
  if (dt3__grow((void **)&d->scratch, &d->scratchcap, nb * 6, sizeof(int))) return TP_ENOMEM;
  int *bv = d->scratch; /* per boundary face: 4 vertices, outside code, face index */
  for (int j = 0; j < nb; j++) {
    int t = d->bnd[j] >> 2, i = d->bnd[j] & 3;
    memcpy(bv + 6 * j, TV(t), 4 * sizeof(int));
    bv[6 * j + i] = v;
    bv[6 * j + 4] = TN(t)[i];
    bv[6 * j + 5] = i;
  }
  int ci = 0;
  const uint32_t hm = (uint32_t)d->hcap - 1;
  for (int j = 0; j < nb; j++) {
    int s;
    if (ci < nc) s = d->cav[ci++];
    else if (d->nfree) s = d->freel[--d->nfree];
    else s = d->nt++;
    int *q = TV(s), *n = TN(s), i = bv[6 * j + 5], o = bv[6 * j + 4];
    memcpy(q, bv + 6 * j, 4 * sizeof(int));
    n[i] = o;
    TN((o >> 2))[(o & 3)] = (s << 2) | i;
    for (int k = 0; k < 4; k++) {
      if (k == i) continue;
      /* face k holds v and the boundary edge of the two vertices other than slots i, k */
      uint32_t a = (uint32_t)q[other2[i][k][0]], b = (uint32_t)q[other2[i][k][1]];
      if (a > b) {
        uint32_t t = a;
        a = b;
        b = t;
      }
      uint32_t h = (a * 0x9E3779B1u + b * 0x85EBCA77u) >> 8 & hm;
      for (;;) {
        struct dt3_hent *e = d->hash + h;
        if (e->stamp != d->hstamp) {
          e->stamp = d->hstamp;
          e->a = a;
          e->b = b;
          e->val = (s << 2) | k;
          break;
        }
        if (e->a == a && e->b == b && e->val >= 0) {
          int w = e->val;
          n[k] = w;
          TN(w >> 2)[w & 3] = (s << 2) | k;
          e->val = -1; /* matched: each boundary edge is shared by exactly two faces */
          break;
        }
        h = (h + 1) & hm;
      }
    }
    d->last = s;
    d->bnd[j] = s; /* bnd[j] is consumed: it becomes the list of new tets */
  }
  /* cavity slots not reused become free */
  if (ci < nc) {
    if (dt3__grow((void **)&d->freel, &d->freecap, d->nfree + nc - ci, sizeof(int))) return TP_ENOMEM;
    for (; ci < nc; ci++) {
      int s = d->cav[ci];
      TV(s)[0] = DT3_DEAD;
      d->freel[d->nfree++] = s;
    }
  }
  d->nlive += nb - nc;
  d->v2t[v] = d->last; /* other vertices' entries go stale lazily: see dt3_vertex_tet */
  return 0;
}

int dt3_insert(struct dt3 *d, const double p[3], int hint)
{
  int v = dt3_push_vertex(d, p);
  if (v < 0) return v;
  int t = dt3_locate(d, p, hint);
  int r = dt3_cavity(d, v, t);
  if (r != 0) {
    dt3_pop_vertex(d);
    return r > 0 ? r - 1 : r; /* an existing vertex id, or an error */
  }
  r = dt3_commit(d, v);
  return r ? r : v;
}

/* the first tetrahedron and its four infinite neighbours, from vertices 0..3 */
static int init_tets(struct dt3 *d)
{
  int q[4] = {0, 1, 2, 3};
  if (pred_orient3d(X(0), X(1), X(2), X(3)) < 0) {
    q[0] = 1;
    q[1] = 0;
  }
  if (grow_tets(d, 5)) return TP_ENOMEM;
  memcpy(TV(0), q, sizeof q);
  for (int i = 0; i < 4; i++) {
    /* the finite tet with vertex i replaced by INF is negative; swap two others to fix, then bring
     * INF to slot 3 by an even permutation */
    int w[4];
    memcpy(w, q, sizeof w);
    w[i] = DT3_INF;
    int a = (i + 1) & 3, b = (i + 2) & 3;
    int t = w[a];
    w[a] = w[b];
    w[b] = t;
    if (i != 3) { /* swap (i,3) and swap the other two: even */
      int o[2], no = 0;
      for (int m = 0; m < 4; m++)
        if (m != i && m != 3) o[no++] = m;
      t = w[i];
      w[i] = w[3];
      w[3] = t;
      t = w[o[0]];
      w[o[0]] = w[o[1]];
      w[o[1]] = t;
    }
    memcpy(TV(i + 1), w, sizeof w);
  }
  /* glue by brute-force face matching */
  for (int t = 0; t < 5; t++)
    for (int i = 0; i < 4; i++) {
      int found = 0;
      for (int u = 0; u < 5 && !found; u++) {
        if (u == t) continue;
        for (int j = 0; j < 4 && !found; j++) {
          int same = 0;
          for (int a = 0; a < 4; a++)
            for (int b = 0; b < 4; b++)
              if (a != i && b != j && TV(t)[a] == TV(u)[b]) same++;
          if (same == 3) {
            TN(t)[i] = (u << 2) | j;
            found = 1;
          }
        }
      }
    }
  d->nt = 5;
  d->nlive = 5;
  for (int k = 0; k < 4; k++) d->v2t[k] = 0;
  d->last = 0;
  return 0;
}

uint32_t dt3_hilbert_key(const double p[3], const double lo[3], double cell)
{
  uint32_t X3[3];
  for (int k = 0; k < 3; k++) {
    double c = (p[k] - lo[k]) / cell;
    X3[k] = c <= 0 ? 0 : c >= 1023 ? 1023 : (uint32_t)c;
  }
  /* Skilling's transpose algorithm (AIP Conf. Proc. 707, 2004), 10 bits per axis */
  const uint32_t M = 1u << 9;
  for (uint32_t Q = M; Q > 1; Q >>= 1) {
    uint32_t P = Q - 1;
    for (int i = 0; i < 3; i++) {
      if (X3[i] & Q) X3[0] ^= P;
      else {
        uint32_t t = (X3[0] ^ X3[i]) & P;
        X3[0] ^= t;
        X3[i] ^= t;
      }
    }
  }
  for (int i = 1; i < 3; i++) X3[i] ^= X3[i - 1];
  uint32_t t = 0;
  for (uint32_t Q = M; Q > 1; Q >>= 1)
    if (X3[2] & Q) t ^= Q - 1;
  for (int i = 0; i < 3; i++) X3[i] ^= t;
  uint32_t h = 0;
  for (int b = 9; b >= 0; b--)
    for (int i = 0; i < 3; i++) h = (h << 1) | ((X3[i] >> b) & 1);
  return h;
}

/* sort a[0..n) of (key << 32 | index) by key: LSD radix on the key's bytes */
static int radix_sort(uint64_t *a, int n)
{
  uint64_t *tmp = malloc((size_t)n * sizeof *tmp);
  if (!tmp) return TP_ENOMEM;
  for (int sh = 32; sh < 64; sh += 8) {
    int cnt[257] = {0};
    for (int i = 0; i < n; i++) cnt[((a[i] >> sh) & 255) + 1]++;
    for (int i = 0; i < 256; i++) cnt[i + 1] += cnt[i];
    for (int i = 0; i < n; i++) tmp[cnt[(a[i] >> sh) & 255]++] = a[i];
    memcpy(a, tmp, (size_t)n * sizeof *a);
  }
  free(tmp);
  return 0;
}

int dt3_build(struct dt3 *d, const double *xyz, int n, int *id_out, char *err, size_t errlen)
{
  int rc = TP_ENOMEM;
  uint64_t *ord = NULL;
  if (n < 4) {
    snprintf(err, errlen, "Delaunay: %d points, at least 4 needed", n);
    return TP_EMESH;
  }
  if (grow_verts(d, n) || grow_tets(d, 7 * n)) goto fail;
  ord = malloc((size_t)n * sizeof *ord);
  if (!ord) goto fail;
  double lo[3] = {xyz[0], xyz[1], xyz[2]}, hi[3] = {xyz[0], xyz[1], xyz[2]};
  for (int i = 0; i < n; i++)
    for (int k = 0; k < 3; k++) {
      double c = xyz[3 * (size_t)i + k];
      if (c < lo[k]) lo[k] = c;
      if (c > hi[k]) hi[k] = c;
    }
  double ext = 0;
  for (int k = 0; k < 3; k++)
    if (hi[k] - lo[k] > ext) ext = hi[k] - lo[k];
  double cell = ext > 0 ? ext / 1023.999 : 1;
  /* BRIO: random permutation, rounds [n/2^(k+1), n/2^k) sorted along the Hilbert curve */
  for (int i = 0; i < n; i++) ord[i] = (uint64_t)i;
  for (int i = n - 1; i > 0; i--) {
    int j = (int)(xrand(&d->rng) % (uint64_t)(i + 1));
    uint64_t t = ord[i];
    ord[i] = ord[j];
    ord[j] = t;
  }
  for (int i = 0; i < n; i++)
    ord[i] |= (uint64_t)dt3_hilbert_key(xyz + 3 * (ord[i] & 0xffffffffu), lo, cell) << 32;
  for (int end = n; end > 0;) {
    int beg = end / 2 < 64 ? 0 : end / 2;
    if (radix_sort(ord + beg, end - beg)) goto fail;
    end = beg;
  }
  /* the first tet: four affinely independent points, moved to the front */
  int pick[4] = {0, -1, -1, -1}, np = 1;
  const double *p0 = xyz + 3 * (ord[0] & 0xffffffffu);
  for (int i = 1; i < n && np < 4; i++) {
    const double *p = xyz + 3 * (ord[i] & 0xffffffffu);
    if (np == 1) {
      if (p[0] != p0[0] || p[1] != p0[1] || p[2] != p0[2]) pick[np++] = i;
    } else if (np == 2) {
      const double *p1 = xyz + 3 * (ord[pick[1]] & 0xffffffffu);
      /* collinear iff orient3d is zero against all three axis offsets */
      int col = 1;
      for (int k = 0; k < 3 && col; k++) {
        double q[3] = {p0[0], p0[1], p0[2]};
        q[k] += 1.0;
        col = pred_orient3d(p0, p1, p, q) == 0;
      }
      if (!col) pick[np++] = i;
    } else {
      const double *p1 = xyz + 3 * (ord[pick[1]] & 0xffffffffu);
      const double *p2 = xyz + 3 * (ord[pick[2]] & 0xffffffffu);
      if (pred_orient3d(p0, p1, p2, p) != 0) pick[np++] = i;
    }
  }
  if (np < 4) {
    snprintf(err, errlen, "Delaunay: all %d points are %s", n, np < 3 ? "collinear" : "coplanar");
    rc = TP_EMESH;
    goto fail;
  }
  for (int k = 1; k < 4; k++) { /* bring the picks to positions 1..3, keeping the rest in order */
    uint64_t t = ord[pick[k]];
    memmove(ord + k + 1, ord + k, (size_t)(pick[k] - k) * sizeof *ord);
    ord[k] = t;
  }
  d->nv = 0;
  for (int k = 0; k < 4; k++) {
    int id = (int)(ord[k] & 0xffffffffu);
    dt3_push_vertex(d, xyz + 3 * (size_t)id);
    if (id_out) id_out[id] = k;
  }
  if ((rc = init_tets(d))) goto fail;
  for (int i = 4; i < n; i++) {
    int id = (int)(ord[i] & 0xffffffffu);
    int v = dt3_insert(d, xyz + 3 * (size_t)id, -1);
    if (v < 0) {
      rc = v;
      snprintf(err, errlen, "Delaunay: insertion failed: %s", tp_strerror(v));
      goto fail;
    }
    if (id_out) id_out[id] = v;
  }
  free(ord);
  return 0;
fail:
  if (rc == TP_ENOMEM) snprintf(err, errlen, "Delaunay: out of memory (%d points)", n);
  free(ord);
  return rc;
}

int dt3_vertex_tet(struct dt3 *d, int v)
{
  int t = d->v2t[v];
  if (t >= 0 && t < d->nt) {
    const int *q = TV(t);
    if (q[0] == v || q[1] == v || q[2] == v || q[3] == v) return t;
  }
  /* stale: the walk to v's own position ends in a tet whose closure holds it, one of v's */
  t = dt3_locate(d, X(v), t);
  const int *q = TV(t);
  if (!(q[0] == v || q[1] == v || q[2] == v || q[3] == v)) return -1;
  d->v2t[v] = t;
  return t;
}

int dt3_count_finite(const struct dt3 *d)
{
  int c = 0;
  for (int t = 0; t < d->nt; t++)
    if (TV(t)[0] != DT3_DEAD && TV(t)[3] != DT3_INF) c++;
  return c;
}
