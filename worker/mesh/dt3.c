/* dt3: Bowyer-Watson Delaunay triangulation with an infinite vertex (see dt3.h).
 *
 * DESIGN. Insertion of vertex v: (1) locate by a visibility walk from the last tet (randomised
 * face order, so it cannot cycle); (2) the cavity, the tets whose circumsphere holds v under the
 * perturbed criterion, grown by breadth-first search over adjacency from the located tet (the
 * conflict region of a Delaunay triangulation is connected and star-shaped from v), each tet
 * tested once thanks to per-slot stamps (in / out), no hash set; each boundary face is recorded
 * at once as the new tet will hold it, (v, f0, f1, f2) with f0 f1 f2 an even reordering of the
 * old tet's face that keeps the infinite vertex last, so the new tet is positive because v sees
 * the face from the old tet's side; (3) the new tets take the cavity's slots (then free ones,
 * then fresh ones) and are glued to each other without any search: the boundary vertices get
 * local numbers 1..31 (0 is the infinite vertex), new tet j writes its three directed boundary
 * edges f0->f1, f1->f2, f2->f0 into a 32x32 table, and the neighbour across edge a->b is the
 * entry of b->a (the boundary is a closed oriented surface, so every directed edge is written once
 * and its reverse read once; the table needs no clearing). Cavities with more boundary vertices
 * (rare: refinement in cdt.c, cospherical input) glue through a small edge hash instead. This is
 * the scheme of Marot, Pellerin and Remacle's HXT kernel ("One machine, one minute, three billion
 * tetrahedra", 2019, section 3); written here for this project's 32-byte record.
 * The predicates' filters are inlined into the walk and the cavity search (an out-of-line call
 * costs about as much as the filter); within dt3_build they take the static bound of the input's
 * box (pred.h), which certifies nearly every sign with no per-call error bound, the rest falling
 * through to the semi-static filter and the exact predicates.
 * Conflict of an infinite tet (a,b,c,INF): v beyond the plane abc, or on it and inside the sphere
 * of the finite tet across abc (whose intersection with the plane is the circle of abc), so the
 * hull case uses the same perturbed insphere as its finite neighbour and the two always agree.
 * Insertion order (BRIO, Amenta-Choi-Rote 2003): each point draws its round at random (round k
 * from the end with probability 2^-(k+1); the rounds before the one expecting 4096-8192 points
 * are merged into it, so below 8192 points there is one round) and one radix sort of (round,
 * Hilbert key) orders everything; the coordinates are gathered into
 * d->xyz in that order once, so vertex ids follow the insertion order and neighbouring tets'
 * coordinates are near each other in memory. On the tet and stamp arrays see tet_alloc. */
#include "dt3.h"

#include <assert.h>
#include <math.h>

#include <stdlib.h>
#include <string.h>

#include "pred.h"
#include "tp_err.h"
#include <stdio.h>

#define X(v) (d->xyz + 3 * (size_t)(v))

int dt3__grow(void **p, int *cap, int need, size_t elem)
{
  if (need <= *cap) return 0;
  int nc = *cap ? *cap : 16;
  while (nc < need)
    nc = nc < (1 << 29) ? nc * 2 : nc + (1 << 28);
  void *q = realloc(*p, (size_t)nc * elem);
  if (!q) return TP_ENOMEM;
  *p = q;
  *cap = nc;
  return 0;
}

/* The tet records and their stamps are malloc-family blocks (callers may grow them themselves
 * with realloc / aligned_alloc and free, as tetq.c does): the first one 64-byte aligned (no
 * 32-byte record straddles two cache lines), grown by realloc, which for blocks this size is
 * glibc's mremap (no copy, no second array at the peak, the page offset and so the alignment
 * kept); pages count only once touched. No transparent-huge-page advice: on this project's
 * virtual machines a huge page's first touch costs about 4 ms of system time, so the 100-odd huge
 * pages of a million points cost 0.3-0.5 s of system time against 0.1 s for the 4 KiB pages'
 * faults, while the user time is the same either way. */
static void *tet_alloc(void *old, size_t bytes)
{
  void *p = NULL;
  if (old)
    p = realloc(old, bytes);
  else if (posix_memalign(&p, 64, bytes))
    p = NULL;
  return p;
}

/* the capacity the tet and vertex arrays grow to from cap to hold need: from 64, doubling, by a
 * quarter past 2^28 */
static int next_cap(int cap, int need)
{
  int nc = cap ? cap : 64;
  while (nc < need)
    nc = nc < (1 << 28) ? nc * 2 : nc + nc / 4;
  return nc;
}

int dt3_reserve(struct dt3 *d, int need)
{
  if (need <= d->tcap) return 0;
  int nc = next_cap(d->tcap, need);
  int *tt = tet_alloc(d->tt, (size_t)nc * 8 * sizeof *tt);
  if (!tt) return TP_ENOMEM;
  d->tt = tt;
  /* the stamps must start at zero: calloc'd (fresh pages, nothing touched past the copy) */
  uint32_t *mk = calloc((size_t)nc, sizeof *mk);
  if (!mk) return TP_ENOMEM; /* tt is larger than tcap says: harmless */
  if (d->mark) memcpy(mk, d->mark, (size_t)d->tcap * sizeof *mk);
  free(d->mark);
  d->mark = mk;
  d->tcap = nc;
  return 0;
}

static int grow_verts(struct dt3 *d, int need)
{
  if (need <= d->vcap) return 0;
  int nc = next_cap(d->vcap, need);
  double *x = realloc(d->xyz, (size_t)nc * 3 * sizeof *x);
  if (!x) return TP_ENOMEM;
  d->xyz = x;
  int *v = realloc(d->v2t, (size_t)nc * sizeof *v); /* set as each vertex comes in */
  if (!v) return TP_ENOMEM;
  d->v2t = v;
  uint8_t *l = realloc(d->vloc, (size_t)nc);
  if (!l) return TP_ENOMEM;
  d->vloc = l;
  d->vcap = nc;
  return 0;
}

int dt3_init(struct dt3 *d, int vcap)
{
  memset(d, 0, sizeof *d);
  d->rng = 0x9E3779B97F4A7C15ull;
  d->last = -1;
  d->ghost = -1;
  if (vcap < 16) vcap = 16;
  d->emap = malloc(32 * 32 * sizeof *d->emap);
  if (!d->emap || grow_verts(d, vcap) || dt3_reserve(d, vcap * 7 + 64)) {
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
  free(d->mark);
  free(d->freel);
  free(d->v2t);
  free(d->vloc);
  free(d->cav);
  free(d->bnd);
  free(d->bf);
  free(d->emap);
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

/* the conflict test whole: the cases the hot path below leaves (an infinite tet, a sign the
 * filter cannot certify) */
static __attribute__((noinline, cold)) int conflict_slow(const struct dt3 *d, int t, int v)
{
  const int *q = TV(t);
  const double *p = X(v);
  if (q[3] != DT3_INF) {
    double s = pred__insphere_semi(X(q[0]), X(q[1]), X(q[2]), X(q[3]), p);
    if (s != 0.0) return s > 0;
    return pred_insphere_sos(X(q[0]), X(q[1]), X(q[2]), X(q[3]), p, q[0], q[1], q[2], q[3], v) > 0;
  }
  double o = pred__orient3d_semi(X(q[0]), X(q[1]), X(q[2]), p);
  if (o == 0.0) o = pred_orient3d(X(q[0]), X(q[1]), X(q[2]), p);
  if (o != 0) return o > 0;
  const int *u = TV(TN(t)[3] >> 2);
  return pred_insphere_sos(X(u[0]), X(u[1]), X(u[2]), X(u[3]), p, u[0], u[1], u[2], u[3], v) > 0;
}

/* The hot path, inlined into the cavity search: a finite tet whose sign the static bound sb
 * certifies (sb: see dt3_build; +inf leaves every call to the semi-static filter). */
static inline __attribute__((always_inline)) int conflict(const struct dt3 *d, int t, int v, double sb)
{
  const int *q = TV(t);
  if (__builtin_expect(q[3] != DT3_INF, 1)) {
    double s = pred__insphere_filt(X(q[0]), X(q[1]), X(q[2]), X(q[3]), X(v), sb);
    if (__builtin_expect(s != 0.0, 1)) return s > 0;
  }
  return conflict_slow(d, t, v);
}

int dt3_conflict(const struct dt3 *d, int t, int v)
{
  return conflict_slow(d, t, v);
}

/* dt3_locate with the static bound sb of orient3d's filter */
static int locate(struct dt3 *d, const double p[3], int hint, double sb)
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
    int r = (int)(dt3_rand(&d->rng) & 3), moved = 0;
    for (int k = 0; k < 4; k++) {
      int i = (r + k) & 3, u = TN(t)[i] >> 2;
      if (u == prev) continue;
      const double *w[4] = {X(q[0]), X(q[1]), X(q[2]), X(q[3])};
      w[i] = p;
      double o = pred__orient3d_filt(w[0], w[1], w[2], w[3], sb);
      if (o == 0.0) o = pred_orient3d(w[0], w[1], w[2], w[3]);
      if (o < 0) {
        prev = t;
        t = u;
        moved = 1;
        break;
      }
    }
    if (!moved || dt3_is_inf(d, t)) return t;
  }
}

int dt3_locate(struct dt3 *d, const double p[3], int hint)
{
  return locate(d, p, hint, INFINITY);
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

/* face i of tet (q0 q1 q2 q3) as the new tet (v, f0, f1, f2) holds it: an even permutation of
 * the tet with q_i replaced by v, the infinite vertex (slot 3) kept last */
static const int face_ord[4][3] = {{1, 2, 3}, {2, 0, 3}, {0, 1, 3}, {1, 0, 2}};

/* dt3_cavity with the static bound sb of insphere's filter */
static int cavity(struct dt3 *d, int v, int start, double sb)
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
  if (d->ghost >= 0) d->mark[d->ghost] = out;
  d->ncav = d->nbnd = 0;
  if (d->cavcap < 256 && dt3__grow((void **)&d->cav, &d->cavcap, 256, sizeof(int)))
    return TP_ENOMEM;
  if (d->bndcap < 512) {
    int c = d->bndcap;
    if (dt3__grow((void **)&d->bnd, &d->bndcap, 512, sizeof(int))) return TP_ENOMEM;
    void *b = realloc(d->bf, (size_t)d->bndcap * sizeof *d->bf);
    if (!b) {
      d->bndcap = c;
      return TP_ENOMEM;
    }
    d->bf = b;
  }
  int *cav = d->cav, ncav = 1, nbnd = 0;
  uint32_t *mark = d->mark;
  cav[0] = start;
  mark[start] = in;
  for (int k = 0; k < 4; k++) {
    __builtin_prefetch(TV(TN(start)[k] >> 2));
    __builtin_prefetch(mark + (TN(start)[k] >> 2));
  }
  for (int h = 0; h < ncav; h++) {
    int t = cav[h];
    const int *q = TV(t), *n = TN(t);
    for (int i = 0; i < 4; i++) {
      int u = n[i] >> 2;
      uint32_t m = mark[u];
      if (m == in) continue;
      if (m != out) {
        if (conflict(d, u, v, sb)) {
          if (ncav == d->cavcap) {
            if (dt3__grow((void **)&d->cav, &d->cavcap, ncav + 1, sizeof(int))) return TP_ENOMEM;
            cav = d->cav;
          }
          mark[u] = in;
          cav[ncav++] = u;
          /* u's record is in cache now: fetch its neighbours' records and stamps, which the
           * search reads when it reaches u (the loads that stall it otherwise) */
          const int *un = TN(u);
          for (int k = 0; k < 4; k++) {
            __builtin_prefetch(TV(un[k] >> 2));
            __builtin_prefetch(mark + (un[k] >> 2));
          }
          continue;
        }
        mark[u] = out;
      }
      if (nbnd == d->bndcap) {
        int c = d->bndcap;
        if (dt3__grow((void **)&d->bnd, &d->bndcap, nbnd + 1, sizeof(int))) return TP_ENOMEM;
        void *b = realloc(d->bf, (size_t)d->bndcap * sizeof *d->bf);
        if (!b) {
          d->bndcap = c;
          return TP_ENOMEM;
        }
        d->bf = b;
      }
      struct dt3_bface *f = d->bf + nbnd;
      f->v[0] = q[face_ord[i][0]];
      f->v[1] = q[face_ord[i][1]];
      f->v[2] = q[face_ord[i][2]];
      f->out = n[i];
      d->bnd[nbnd++] = (t << 2) | i;
    }
    d->ncav = ncav;
    d->nbnd = nbnd;
  }
  d->ncav = ncav;
  d->nbnd = nbnd;
  return 0;
}

int dt3_cavity(struct dt3 *d, int v, int start)
{
  return cavity(d, v, start, INFINITY);
}

static int hash_prepare(struct dt3 *d, int n)
{
  int need = 64;
  while (need < 4 * n)
    need *= 2;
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

/* the fallback gluing of dt3_commit: new tets s = bnd[j] (v, f0, f1, f2), face k > 0 holds v and
 * the boundary edge of the two f's other than f_(k-1); matched through a hash on the edge */
static void glue_hash(struct dt3 *d, int nb)
{
  static const int ek[4][2] = {{0, 0}, {2, 3}, {3, 1}, {1, 2}}; /* slots of face k's edge */
  const uint32_t hm = (uint32_t)d->hcap - 1;
  for (int j = 0; j < nb; j++) {
    int s = d->bnd[j];
    const int *q = TV(s);
    for (int k = 1; k < 4; k++) {
      uint32_t a = (uint32_t)q[ek[k][0]], b = (uint32_t)q[ek[k][1]];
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
          TN(s)[k] = w;
          TN(w >> 2)[w & 3] = (s << 2) | k;
          e->val = -1; /* matched: each boundary edge is shared by exactly two faces */
          break;
        }
        h = (h + 1) & hm;
      }
    }
  }
}

int dt3_commit(struct dt3 *d, int v)
{
  const int nb = d->nbnd, nc = d->ncav;
  /* slots: the cavity's, then free ones, then new */
  int extra = nb - nc;
  if (extra > 0) {
    int fromfree = extra < d->nfree ? extra : d->nfree;
    if (dt3_reserve(d, d->nt + extra - fromfree)) return TP_ENOMEM;
  }
  if (nc > nb && dt3__grow((void **)&d->freel, &d->freecap, d->nfree + nc - nb, sizeof(int)))
    return TP_ENOMEM;
  const struct dt3_bface *bf = d->bf;
  /* local numbers of the boundary vertices: 0 the infinite vertex (only ever in v[2]), then
   * 1..31; loc[j] packs face j's three, 5 bits each */
  uint8_t *vl = d->vloc;
  int fast = nb <= 60, *tt = d->tt, *emap = d->emap, s = -1;
  uint16_t loc[60];
  if (fast) {
    for (int j = 0; j < nb && fast; j++) {
      if (bf[j].v[0] < 0 || bf[j].v[1] < 0) { /* INF not last: a tet a caller built; the hash */
        fast = 0;
        break;
      }
      vl[bf[j].v[0]] = vl[bf[j].v[1]] = 0;
      if (bf[j].v[2] >= 0) vl[bf[j].v[2]] = 0;
    }
    /* a vertex's first face numbers it; selects, not branches (whether a vertex is new is a coin
     * toss to the branch predictor) */
    int nl = 1;
    for (int j = 0; j < nb && fast; j++) {
      int w0 = bf[j].v[0], w1 = bf[j].v[1], w2 = bf[j].v[2];
      int l0 = vl[w0], z0 = l0 == 0;
      l0 = z0 ? nl : l0;
      vl[w0] = (uint8_t)l0;
      nl += z0;
      int l1 = vl[w1], z1 = l1 == 0;
      l1 = z1 ? nl : l1;
      vl[w1] = (uint8_t)l1;
      nl += z1;
      int l2 = 0;
      if (w2 >= 0) {
        l2 = vl[w2];
        int z2 = l2 == 0;
        l2 = z2 ? nl : l2;
        vl[w2] = (uint8_t)l2;
        nl += z2;
      }
      if (nl > 32) { /* more than 31 boundary vertices (the 8-bit numbers may have wrapped) */
        fast = 0;
        break;
      }
      loc[j] = (uint16_t)(l0 | l1 << 5 | l2 << 10);
    }
  }
  if (!fast && hash_prepare(d, nb)) return TP_ENOMEM;
  for (int j = 0; j < nb; j++) {
    if (j < nc)
      s = d->cav[j];
    else if (d->nfree)
      s = d->freel[--d->nfree];
    else
      s = d->nt++;
    int *q = tt + 8 * (size_t)s, o = bf[j].out;
    q[0] = v;
    q[1] = bf[j].v[0];
    q[2] = bf[j].v[1];
    q[3] = bf[j].v[2];
    q[4] = o;
    tt[8 * (size_t)(o >> 2) + 4 + (o & 3)] = s << 2;
    d->bnd[j] = s; /* bnd[j] is consumed: it becomes the list of new tets */
    if (fast) {
      int l0 = loc[j] & 31, l1 = loc[j] >> 5 & 31, l2 = loc[j] >> 10;
      emap[l1 * 32 + l2] = (s << 2) | 1;
      emap[l2 * 32 + l0] = (s << 2) | 2;
      emap[l0 * 32 + l1] = (s << 2) | 3;
    }
  }
  if (fast) {
    for (int j = 0; j < nb; j++) {
      int *n = tt + 8 * (size_t)d->bnd[j] + 4;
      int l0 = loc[j] & 31, l1 = loc[j] >> 5 & 31, l2 = loc[j] >> 10;
      n[1] = emap[l2 * 32 + l1];
      n[2] = emap[l0 * 32 + l2];
      n[3] = emap[l1 * 32 + l0];
    }
  } else
    glue_hash(d, nb);
  /* cavity slots not reused become free */
  for (int ci = nb; ci < nc; ci++) {
    int t = d->cav[ci];
    TV(t)[0] = DT3_DEAD;
    d->freel[d->nfree++] = t;
  }
  d->last = s;
  d->nlive += nb - nc;
  d->v2t[v] = s; /* other vertices' entries go stale lazily: see dt3_vertex_tet */
  if (DT3_CHECKS) /* the new tets positive and glued both ways, to each other and to the outside */
    for (int j = 0; j < nb; j++) dt3__check_tet(d, d->bnd[j]);
  return 0;
}

#if !defined(TP_CHECK) && !defined(__SANITIZE_ADDRESS__)
int dt3_checks;

/* Read once, before main: the checks are the same for the whole run. */
__attribute__((constructor)) static void dt3_checks_from_env(void)
{
  const char *e = getenv("TP_CHECK");
  dt3_checks = e && *e && strcmp(e, "0") != 0;
}
#endif

void dt3__check_tet(const struct dt3 *d, int t)
{
  const int *q = TV(t), *n = TN(t);
  assert(t >= 0 && t < d->nt && q[0] != DT3_DEAD);
  if (q[0] >= 0 && q[1] >= 0 && q[2] >= 0 && q[3] >= 0)
    assert(pred_orient3d(X(q[0]), X(q[1]), X(q[2]), X(q[3])) > 0);
  for (int i = 0; i < 4; i++) {
    int u = n[i] >> 2, j = n[i] & 3;
    if (u == d->ghost) continue; /* the region's outside: it names no tet back */
    assert(u >= 0 && u < d->nt && TV(u)[0] != DT3_DEAD);
    assert(TN(u)[j] == (t << 2 | i));
    for (int k = 0; k < 4; k++) /* face i of t is face j of u */
      if (k != i)
        assert((q[k] == TV(u)[0] && j != 0) || (q[k] == TV(u)[1] && j != 1) || (q[k] == TV(u)[2] && j != 2) ||
               (q[k] == TV(u)[3] && j != 3));
  }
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
  if (dt3_reserve(d, 5)) return TP_ENOMEM;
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
  for (int k = 0; k < 4; k++)
    d->v2t[k] = 0;
  d->last = 0;
  if (DT3_CHECKS)
    for (int t = 0; t < 5; t++) dt3__check_tet(d, t);
  return 0;
}

/* every bit of the low 10 of x moved to bit 3i (the 3D interleave) */
static inline uint32_t spread3(uint32_t x)
{
  x &= 0x3ff;
  x = (x | (x << 16)) & 0x030000ff;
  x = (x | (x << 8)) & 0x0300f00f;
  x = (x | (x << 4)) & 0x030c30c3;
  x = (x | (x << 2)) & 0x09249249;
  return x;
}

/* Hilbert key of p with `bits` (<= 10) bits per axis in the box [lo, lo + 2^bits * cell):
 * Skilling's transpose algorithm (AIP Conf. Proc. 707, 2004), written without branches (the
 * bit tests are random, so branches would mispredict half the time) */
static uint32_t hilbert(const double p[3], const double lo[3], double cell, int bits)
{
  uint32_t X3[3], top = (1u << bits) - 1;
  for (int k = 0; k < 3; k++) {
    double c = (p[k] - lo[k]) / cell;
    X3[k] = c <= 0 ? 0 : c >= top ? top : (uint32_t)c;
  }
  const uint32_t M = 1u << (bits - 1);
  for (uint32_t Q = M; Q > 1; Q >>= 1) {
    uint32_t P = Q - 1;
    for (int i = 0; i < 3; i++) {
      uint32_t m = 0u - ((X3[i] & Q) != 0);  /* all ones when the bit is set */
      uint32_t t = (X3[0] ^ X3[i]) & P & ~m; /* else exchange the low bits of X0 and Xi */
      X3[0] ^= (P & m) | t;                  /* set: invert the low bits of X0 */
      X3[i] ^= t;
    }
  }
  X3[1] ^= X3[0];
  X3[2] ^= X3[1];
  uint32_t t = 0;
  for (uint32_t Q = M; Q > 1; Q >>= 1)
    t ^= (Q - 1) & (0u - ((X3[2] & Q) != 0));
  for (int i = 0; i < 3; i++)
    X3[i] ^= t;
  return spread3(X3[0]) << 2 | spread3(X3[1]) << 1 | spread3(X3[2]);
}

uint32_t dt3_hilbert_key(const double p[3], const double lo[3], double cell)
{
  return hilbert(p, lo, cell, 10);
}

/* sort a[0..n) of (key << 32 | index) by key: LSD radix, three passes of 11 bits (a pass whose
 * digit is the same everywhere is skipped) */
static int radix_sort(uint64_t *a, int n)
{
  uint64_t *tmp = malloc((size_t)n * sizeof *tmp), *src = a, *dst = tmp;
  int *cnt = malloc(2049 * sizeof *cnt);
  if (!tmp || !cnt) {
    free(tmp);
    free(cnt);
    return TP_ENOMEM;
  }
  for (int sh = 32; sh < 64; sh += 11) {
    memset(cnt, 0, 2049 * sizeof *cnt);
    for (int i = 0; i < n; i++)
      cnt[((src[i] >> sh) & 2047) + 1]++;
    if (cnt[((src[0] >> sh) & 2047) + 1] == n) continue;
    for (int i = 0; i < 2048; i++)
      cnt[i + 1] += cnt[i];
    for (int i = 0; i < n; i++)
      dst[cnt[(src[i] >> sh) & 2047]++] = src[i];
    uint64_t *t = src;
    src = dst;
    dst = t;
  }
  if (src != a) memcpy(a, src, (size_t)n * sizeof *a);
  free(tmp);
  free(cnt);
  return 0;
}

int dt3_build(struct dt3 *d, const double *xyz, int n, int *id_out, char *err, size_t errlen)
{
  int rc = TP_ENOMEM;
  uint64_t *ord = NULL;
  if (n < 4) {
    return tp_fail(err, errlen, TP_EMESH, "Delaunay: %d points, at least 4 needed", n);
  }
  if (grow_verts(d, n) || dt3_reserve(d, 7 * n)) goto fail;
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
  double cell = ext > 0 ? ext / 511.999 : 1;
  /* Static filter bounds: every coordinate difference the build's predicates form is one of two
   * input points, at most the box's extent on that axis (and so is its rounded value: rounding is
   * monotone), and the semi-static bounds grow with their arguments, so these bounds are at least
   * the semi-static ones of every call; a determinant above them is certain without the maxima. */
  const double dx = hi[0] - lo[0], dy = hi[1] - lo[1], dz = hi[2] - lo[2];
  const double osb = pred__orient3d_bound(dx, dy, dz), isb = pred__insphere_bound(dx, dy, dz);
  /* BRIO: point i goes to round r (counted from the last, largest round) with probability
   * 2^-(r+1), rounds past rmax merged into the first; one sort by (first-to-last round index,
   * 27-bit Hilbert key) */
  int rmax = 0;
  while (rmax < 31 && ((int64_t)n >> (rmax + 13)) > 0)
    rmax++;
  for (int i = 0; i < n; i++) {
    uint64_t x = dt3_rand(&d->rng) | (1ull << 40);
    int r = __builtin_ctzll(x);
    if (r > rmax) r = rmax;
    uint32_t key = (uint32_t)(rmax - r) << 27 | hilbert(xyz + 3 * (size_t)i, lo, cell, 9);
    ord[i] = (uint64_t)key << 32 | (uint32_t)i;
  }
  if (radix_sort(ord, n)) goto fail;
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
    rc = tp_fail(err, errlen, TP_EMESH, "Delaunay: all %d points are %s", n, np < 3 ? "collinear" : "coplanar");
    goto fail;
  }
  for (int k = 1; k < 4; k++) { /* bring the picks to positions 1..3, keeping the rest in order */
    uint64_t t = ord[pick[k]];
    memmove(ord + k + 1, ord + k, (size_t)(pick[k] - k) * sizeof *ord);
    ord[k] = t;
  }
  /* coordinates in insertion order; a duplicate leaves no id, later points move down */
  for (int i = 0; i < n; i++) {
    const double *p = xyz + 3 * (ord[i] & 0xffffffffu);
    double *q = X(i);
    q[0] = p[0];
    q[1] = p[1];
    q[2] = p[2];
  }
  for (int k = 0; k < 4; k++) {
    d->v2t[k] = -1;
    if (id_out) id_out[ord[k] & 0xffffffffu] = k;
  }
  d->nv = 4;
  if ((rc = init_tets(d))) goto fail;
  for (int i = 4; i < n; i++) {
    int v = d->nv;
    if (v < i) memcpy(X(v), X(i), 3 * sizeof(double));
    d->v2t[v] = -1;
    d->nv = v + 1;
    int t = locate(d, X(v), -1, osb);
    int r = cavity(d, v, t, isb);
    if (r == 0)
      r = dt3_commit(d, v);
    else if (r > 0) { /* a duplicate of vertex r - 1 */
      d->nv = v;
      v = r - 1;
      r = 0;
    }
    if (r < 0) {
      rc = tp_fail(err, errlen, r, "Delaunay: insertion failed: %s", tp_strerror(r));
      goto fail;
    }
    if (id_out) id_out[ord[i] & 0xffffffffu] = v;
  }
  free(ord);
  return 0;
fail:
  if (rc == TP_ENOMEM) tp_fail(err, errlen, rc, "Delaunay: out of memory (%d points)", n);
  free(ord);
  return rc;
}

int dt3_vertex_tet(struct dt3 *d, int v)
{
  int t = d->v2t[v];
  if (t >= 0 && t < d->nt) {
    const int *q = TV(t);
    if (q[0] != DT3_DEAD && (q[0] == v || q[1] == v || q[2] == v || q[3] == v)) return t;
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
