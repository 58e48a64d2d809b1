/* gcut: seeded binary graph cut (see gcut.h). The max-flow follows Boykov and Kolmogorov 2004
 * (IEEE PAMI 26(9), section 3.2 and Fig. 4) with the distance and time-stamp heuristic of their
 * adoption stage (section 3.2.3, as in Kolmogorov's maxflow 3.0): on a grid, so an arc is a node
 * and a direction, its reverse the neighbour and the opposite direction. */
#include "gcut.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "clock.h"
#include "gauss.h"
#include "mark.h"
#include "organ.h"
#include "tp_err.h"

#define NONE UINT32_MAX
/* parent[v]: a direction 0..25 (the arc from v to its parent), or one of these */
#define P_TERM 0xFD /* a child of the terminal of its tree */
#define P_ORPH 0xFE
#define P_FREE 0xFF
enum { T_FREE = 0, T_S = 1, T_T = 2 };
#define INF_D 0x7fffffff
#define HARD (1 << 29) /* a hard constraint's t-link: more than all of a node's n-links */

void gcut_params_default(struct gcut_params *p)
{
  memset(p, 0, sizeof *p);
  p->nbh = 6;
  p->lambda = 1;
  p->seed_radius_mm = 3;
  p->k = 5;
  p->min_tol = 10;
  p->sigma_mm = 1;
  p->star = GCUT_STAR_MULTI;
  p->local_mm = 10;
  p->centres_max = 16;
  p->centre_gap_mm = 12;
  p->centre_depth_mm = 5;
  p->iters = 2;
  p->model = GCUT_BAND;
  p->band_k = 2.5;
  p->raw_sd = 1;
}

/* Directions in the lexicographic order of (dz, dy, dx): the set is symmetric, so negating a
 * direction reverses the order and the reverse of k is nbh - 1 - k. */
void gcut_dir(int nbh, int k, int d[3])
{
  int n = 0;
  for (int dz = -1; dz <= 1; dz++)
    for (int dy = -1; dy <= 1; dy++)
      for (int dx = -1; dx <= 1; dx++) {
        int l1 = abs(dx) + abs(dy) + abs(dz);
        if (!l1 || (nbh == 6 && l1 > 1)) continue;
        if (n++ == k) {
          d[0] = dx, d[1] = dy, d[2] = dz;
          return;
        }
      }
  d[0] = d[1] = d[2] = 0;
}

/* ---- Boykov-Kolmogorov max-flow ---- */

struct bk {
  int K;
  ptrdiff_t off[26];
  int32_t *cap, *tr;  /* tr: residual t-link, > 0 from the source, < 0 to the sink */
  uint8_t *parent, *tree;
  uint32_t *next;     /* active FIFO: NONE = not active, the last one points to itself */
  uint32_t head, tail;
  int32_t *ts, *dist; /* time stamp and distance to the terminal (section 3.2.3's heuristic) */
  uint32_t *orph;     /* orphan deque, a ring of size cap_orph */
  size_t cap_orph, o_first, o_count;
  int32_t time;
};

static void activate(struct bk *b, uint32_t v)
{
  if (b->next[v] != NONE) return;
  if (b->tail != NONE) b->next[b->tail] = v;
  else b->head = v;
  b->tail = v;
  b->next[v] = v;
}

/* The next active node still in a tree (the FIFO of section 3.2: "active nodes"). */
static uint32_t next_active(struct bk *b)
{
  for (;;) {
    uint32_t v = b->head;
    if (v == NONE) return NONE;
    if (b->next[v] == v) b->head = b->tail = NONE;
    else b->head = b->next[v];
    b->next[v] = NONE;
    if (b->tree[v] != T_FREE) return v;
  }
}

/* Orphans made by an augmentation go to the front, those made by an adoption to the rear
 * (maxflow 3.0's order); any order gives a maximum flow. */
static void orphan(struct bk *b, uint32_t v, int front)
{
  b->parent[v] = P_ORPH;
  if (front) {
    b->o_first = (b->o_first + b->cap_orph - 1) % b->cap_orph;
    b->orph[b->o_first] = v;
  } else {
    b->orph[(b->o_first + b->o_count) % b->cap_orph] = v;
  }
  b->o_count++;
}

/* Augmentation (section 3.2.2): the path source -> ... -> s -> t -> ... -> sink, s in S, t in T
 * and k the arc s -> t; pushes its bottleneck and makes orphans of the nodes whose arc to their
 * parent it saturates. Returns the bottleneck. */
static int32_t augment(struct bk *b, uint32_t s, int k, uint32_t t)
{
  const int K = b->K;
  int32_t m = b->cap[(size_t)s * K + k];
  uint32_t v;
  for (v = s; b->parent[v] != P_TERM;) {
    int a = b->parent[v];
    uint32_t u = (uint32_t)(v + b->off[a]);
    int32_t r = b->cap[(size_t)u * K + (K - 1 - a)]; /* the tree arc u -> v */
    if (r < m) m = r;
    v = u;
  }
  if (b->tr[v] < m) m = b->tr[v];
  for (v = t; b->parent[v] != P_TERM;) {
    int a = b->parent[v];
    int32_t r = b->cap[(size_t)v * K + a]; /* v -> its parent */
    if (r < m) m = r;
    v = (uint32_t)(v + b->off[a]);
  }
  if (-b->tr[v] < m) m = -b->tr[v];
  b->cap[(size_t)s * K + k] -= m;
  b->cap[(size_t)t * K + (K - 1 - k)] += m;
  for (v = s; b->parent[v] != P_TERM;) {
    int a = b->parent[v];
    uint32_t u = (uint32_t)(v + b->off[a]);
    b->cap[(size_t)v * K + a] += m;
    if ((b->cap[(size_t)u * K + (K - 1 - a)] -= m) == 0) orphan(b, v, 1);
    v = u;
  }
  if ((b->tr[v] -= m) == 0) orphan(b, v, 1);
  for (v = t; b->parent[v] != P_TERM;) {
    int a = b->parent[v];
    uint32_t u = (uint32_t)(v + b->off[a]);
    b->cap[(size_t)u * K + (K - 1 - a)] += m;
    if ((b->cap[(size_t)v * K + a] -= m) == 0) orphan(b, v, 1);
    v = u;
  }
  if ((b->tr[v] += m) == 0) orphan(b, v, 1);
  return m;
}

/* Adoption (section 3.2.3) of orphan v of tree tr: a new parent among its neighbours of the same
 * tree joined to v by a residual arc and rooted at the terminal (not at an orphan), the one
 * closest to the terminal; else v becomes free, its children orphans, and the neighbours that
 * could reach it active. */
static void adopt(struct bk *b, uint32_t v)
{
  const int K = b->K, t = b->tree[v];
  int kmin = -1;
  int32_t dmin = INF_D;
  for (int k = 0; k < K; k++) {
    uint32_t j = (uint32_t)(v + b->off[k]);
    if (b->tree[j] != t || b->parent[j] == P_FREE) continue;
    int32_t r = t == T_S ? b->cap[(size_t)j * K + (K - 1 - k)] : b->cap[(size_t)v * K + k];
    if (r <= 0) continue;
    /* the origin of j: up its parents to a node stamped in this round, the terminal or an orphan */
    int32_t d = 0;
    uint32_t u = j;
    for (;;) {
      if (b->ts[u] == b->time) { d += b->dist[u]; break; }
      int a = b->parent[u];
      d++;
      if (a == P_TERM) { b->ts[u] = b->time; b->dist[u] = 1; break; }
      if (a == P_ORPH) { d = INF_D; break; }
      u = (uint32_t)(u + b->off[a]);
    }
    if (d == INF_D) continue;
    if (d < dmin) kmin = k, dmin = d;
    for (u = j; b->ts[u] != b->time; u = (uint32_t)(u + b->off[b->parent[u]])) {
      b->ts[u] = b->time;
      b->dist[u] = d--;
    }
  }
  if (kmin >= 0) {
    b->parent[v] = (uint8_t)kmin;
    b->ts[v] = b->time;
    b->dist[v] = dmin + 1;
    return;
  }
  b->tree[v] = T_FREE;
  b->parent[v] = P_FREE;
  for (int k = 0; k < K; k++) {
    uint32_t j = (uint32_t)(v + b->off[k]);
    if (b->tree[j] != t || b->parent[j] == P_FREE) continue;
    int32_t r = t == T_S ? b->cap[(size_t)j * K + (K - 1 - k)] : b->cap[(size_t)v * K + k];
    if (r > 0) activate(b, j);
    int a = b->parent[j];
    if (a != P_TERM && a != P_ORPH && j + b->off[a] == v) orphan(b, j, 0);
  }
}

int gcut_maxflow(struct gcut_graph *g, uint8_t *side, long long *flow, struct gcut_flow_stats *fs,
                 char *err, size_t errlen)
{
  struct bk b = {0};
  const int K = g->nbh, n0 = g->dim[0], n1 = g->dim[1], n2 = g->dim[2];
  int rc = 0;
  if (K != 6 && K != 26) return tp_fail(err, errlen, TP_EINVAL, "graphcut: %d neighbours (6 or 26)", K);
  if (n0 < 1 || n1 < 1 || n2 < 1) return tp_fail(err, errlen, TP_EINVAL, "graphcut: empty grid");
  size_t M = vol_nvox3(g->dim);
  if (M >= NONE) return tp_fail(err, errlen, TP_EINVAL, "graphcut: grid too large");
  b.K = K;
  for (int k = 0; k < K; k++) {
    int d[3];
    gcut_dir(K, k, d);
    b.off[k] = d[0] + (ptrdiff_t)d[1] * n0 + (ptrdiff_t)d[2] * n0 * n1;
  }
  /* the contract: capacities >= 0, and no node on a face (so no bounds checks below) */
  for (size_t v = 0; v < M; v++) {
    int x = (int)(v % n0), y = (int)(v / n0 % n1), z = (int)(v / ((size_t)n0 * n1));
    int face = x == 0 || y == 0 || z == 0 || x == n0 - 1 || y == n1 - 1 || z == n2 - 1;
    if (g->cs[v] < 0 || g->ct[v] < 0 || (face && (g->cs[v] || g->ct[v])))
      return tp_fail(err, errlen, TP_EINVAL, "graphcut: t-link of voxel %zu negative or on a face", v);
    for (int k = 0; k < K; k++) {
      int32_t c = g->cap[v * K + k];
      if (c < 0) return tp_fail(err, errlen, TP_EINVAL, "graphcut: negative capacity");
      if (!c || !face) continue;
      return tp_fail(err, errlen, TP_EINVAL, "graphcut: an arc leaves voxel %zu on a face", v);
    }
    if (face) /* arcs into a face voxel */
      for (int k = 0; k < K; k++) {
        int d[3];
        gcut_dir(K, k, d);
        int x2 = x - d[0], y2 = y - d[1], z2 = z - d[2];
        if (x2 < 0 || y2 < 0 || z2 < 0 || x2 >= n0 || y2 >= n1 || z2 >= n2) continue;
        if (g->cap[(v - b.off[k]) * K + k])
          return tp_fail(err, errlen, TP_EINVAL, "graphcut: an arc enters voxel %zu on a face", v);
      }
  }
  b.cap = g->cap;
  b.tr = malloc(sizeof(int32_t) * M);
  b.parent = malloc(M);
  b.tree = malloc(M);
  b.next = malloc(sizeof(uint32_t) * M);
  b.ts = malloc(sizeof(int32_t) * M);
  b.dist = malloc(sizeof(int32_t) * M);
  b.cap_orph = M;
  b.orph = malloc(sizeof(uint32_t) * M);
  if (!b.tr || !b.parent || !b.tree || !b.next || !b.ts || !b.dist || !b.orph) { rc = TP_ENOMEM; goto fail; }
  long long f = 0, naug = 0;
  b.head = b.tail = NONE;
  /* t-links: the flow min(cs, ct) goes straight through the node; what is left is one t-link */
  for (size_t v = 0; v < M; v++) {
    int32_t a = g->cs[v], c = g->ct[v];
    f += a < c ? a : c;
    b.tr[v] = a - c;
    b.next[v] = NONE;
    b.ts[v] = 0;
    b.dist[v] = 1;
    if (b.tr[v]) {
      b.tree[v] = b.tr[v] > 0 ? T_S : T_T;
      b.parent[v] = P_TERM;
      activate(&b, (uint32_t)v);
    } else {
      b.tree[v] = T_FREE;
      b.parent[v] = P_FREE;
    }
  }
  uint32_t cur = NONE;
  for (;;) {
    if (cur != NONE) {
      b.next[cur] = NONE;
      if (b.tree[cur] == T_FREE) cur = NONE;
    }
    if (cur == NONE && (cur = next_active(&b)) == NONE) break;
    /* growth (section 3.2.1): the active node's tree takes its free neighbours over residual arcs
     * (S: from cur; T: into cur) until it touches the other tree */
    uint32_t ps = NONE, pt = NONE;
    int pk = -1;
    if (b.tree[cur] == T_S) {
      for (int k = 0; k < K; k++) {
        if (b.cap[(size_t)cur * K + k] <= 0) continue;
        uint32_t q = (uint32_t)(cur + b.off[k]);
        if (b.tree[q] == T_FREE) {
          b.tree[q] = T_S;
          b.parent[q] = (uint8_t)(K - 1 - k);
          b.ts[q] = b.ts[cur];
          b.dist[q] = b.dist[cur] + 1;
          activate(&b, q);
        } else if (b.tree[q] == T_T) {
          ps = cur, pt = q, pk = k;
          break;
        } else if (b.ts[q] <= b.ts[cur] && b.dist[q] > b.dist[cur]) {
          /* a shorter path to the terminal through cur (the heuristic's re-parenting) */
          b.parent[q] = (uint8_t)(K - 1 - k);
          b.ts[q] = b.ts[cur];
          b.dist[q] = b.dist[cur] + 1;
        }
      }
    } else {
      for (int k = 0; k < K; k++) {
        uint32_t q = (uint32_t)(cur + b.off[k]);
        if (b.cap[(size_t)q * K + (K - 1 - k)] <= 0) continue;
        if (b.tree[q] == T_FREE) {
          b.tree[q] = T_T;
          b.parent[q] = (uint8_t)(K - 1 - k);
          b.ts[q] = b.ts[cur];
          b.dist[q] = b.dist[cur] + 1;
          activate(&b, q);
        } else if (b.tree[q] == T_S) {
          ps = q, pt = cur, pk = K - 1 - k;
          break;
        } else if (b.ts[q] <= b.ts[cur] && b.dist[q] > b.dist[cur]) {
          b.parent[q] = (uint8_t)(K - 1 - k);
          b.ts[q] = b.ts[cur];
          b.dist[q] = b.dist[cur] + 1;
        }
      }
    }
    if (ps == NONE) {
      cur = NONE; /* cur has no residual arc left to a free node or the other tree: passive */
      continue;
    }
    b.next[cur] = cur; /* cur stays the current node (active, not queued) */
    b.time++;
    f += augment(&b, ps, pk, pt);
    naug++;
    while (b.o_count) {
      uint32_t v = b.orph[b.o_first];
      b.o_first = (b.o_first + 1) % b.cap_orph;
      b.o_count--;
      adopt(&b, v);
    }
  }
  for (size_t v = 0; v < M; v++) side[v] = b.tree[v] == T_S;
  /* the residual t-links back into cs / ct */
  for (size_t v = 0; v < M; v++) {
    g->cs[v] = b.tr[v] > 0 ? b.tr[v] : 0;
    g->ct[v] = b.tr[v] < 0 ? -b.tr[v] : 0;
  }
  *flow = f;
  if (fs) {
    fs->augmentations = naug;
    fs->bytes = M * (sizeof(int32_t) * 3 + sizeof(uint32_t) * 2 + 2);
  }
fail:
  free(b.tr);
  free(b.parent);
  free(b.tree);
  free(b.next);
  free(b.ts);
  free(b.dist);
  free(b.orph);
  return rc;
}

/* ---- the energy on the volume ---- */

#define HIST_BINS 256
#define D_MAX 100.0 /* a regional term's cap, energy units: a likelihood ratio of e^100 is certain */

int gcut_segment(const struct volume *img, const int seed[3], const struct gcut_params *p,
                 struct mask *out, struct gcut_stats *st, char *err, size_t errlen)
{
  memset(out, 0, sizeof *out);
  const int n0 = img->dim[0], n1 = img->dim[1], n2 = img->dim[2], K = p->nbh;
  const size_t N = vol_nvox3(img->dim);
  float *s = NULL;
  uint8_t *lab = NULL, *side = NULL, *prev = NULL, *cid = NULL;
  float *dc = NULL, *mloc = NULL, *wloc = NULL;
  uint32_t *queue = NULL;
  struct gcut_graph g = {{0}, K, NULL, NULL, NULL};
  int rc;
  double t0 = clock_now();
  if (!img->data || (K != 6 && K != 26) || !(p->lambda >= 0) || !(p->seed_radius_mm >= 0) ||
      !(p->sigma_mm >= 0) || !(p->k >= 0) || !(p->min_tol >= 0) || p->iters < 1 || !(p->band_k > 0) ||
      (p->model != GCUT_BAND && p->model != GCUT_LIKELIHOOD) || N >= NONE || p->star < GCUT_STAR_NONE ||
      p->star > GCUT_STAR_MULTI || p->centres_max < 1 || p->centres_max > GCUT_CENTRES_MAX ||
      !(p->centre_gap_mm > 0) || !(p->centre_depth_mm >= 0) || !(p->local_mm >= 0))
    return tp_fail(err, errlen, TP_EINVAL, "graphcut: invalid parameters");
  for (int a = 0; a < 3; a++)
    if (seed[a] < 0 || seed[a] >= img->dim[a])
      return tp_fail(err, errlen, TP_ESEED, "graphcut: seed voxel outside the grid");
  s = malloc(sizeof(float) * N);
  lab = malloc(N);
  queue = malloc(sizeof(uint32_t) * N);
  if (!s || !lab || !queue) { rc = TP_ENOMEM; goto fail; }
  /* the hard constraints, the watershed's markers (mark.h): organ seeds (lab 1) the ball, whose
   * unsmoothed s.d. sets the background seeds' tolerance (smoothing shrinks the ball's s.d. far
   * below the organ's spread); background seeds (lab 2) the in-plane faces and the values far
   * from the ball's */
  struct mark_params mp = {p->lo, p->hi, p->seed_radius_mm, p->sigma_mm, p->k, p->min_tol, p->nthreads};
  struct mark_stats ms;
  if ((rc = mark_seeds(img, seed, &mp, s, lab, &ms))) goto fail;
  const long long nb = ms.organ, nbg = ms.background;
  const double sd0 = ms.seed_sd;
  if (!nbg) { rc = tp_fail(err, errlen, TP_EEMPTY, "graphcut: no background seed"); goto fail; }
  double sp[3];
  vol_spacing(img->ijk_to_lps, sp);
  size_t nq = 0;
  for (size_t v = 0; v < N; v++)
    if (lab[v] == MARK_ORGAN) queue[nq++] = (uint32_t)v;
  /* the graph's voxels (lab 1 and 3): connected to the ball through voxels that are no
   * background seeds, breadth first over the chosen neighbourhood */
  int dir[26][3];
  ptrdiff_t off[26];
  double wdist[26], spmin = fmin(sp[0], fmin(sp[1], sp[2]));
  for (int k = 0; k < K; k++) {
    gcut_dir(K, k, dir[k]);
    off[k] = dir[k][0] + (ptrdiff_t)dir[k][1] * n0 + (ptrdiff_t)dir[k][2] * n0 * n1;
    double d2 = 0;
    for (int a = 0; a < 3; a++) d2 += dir[k][a] * sp[a] * dir[k][a] * sp[a];
    wdist[k] = spmin / sqrt(d2); /* 1 / dist(p, q), dist in units of the smallest spacing */
  }
  int dix[27];
  for (int k = 0; k < K; k++) dix[(dir[k][2] + 1) * 9 + (dir[k][1] + 1) * 3 + dir[k][0] + 1] = k;
  int lo[3] = {seed[0], seed[1], seed[2]}, hi[3] = {seed[0], seed[1], seed[2]};
  for (size_t h = 0; h < nq; h++) {
    size_t v = queue[h];
    int c[3] = {(int)(v % n0), (int)(v / n0 % n1), (int)(v / ((size_t)n0 * n1))};
    for (int a = 0; a < 3; a++) {
      if (c[a] < lo[a]) lo[a] = c[a];
      if (c[a] > hi[a]) hi[a] = c[a];
    }
    for (int k = 0; k < K; k++) {
      int x = c[0] + dir[k][0], y = c[1] + dir[k][1], z = c[2] + dir[k][2];
      if (x < 0 || y < 0 || z < 0 || x >= n0 || y >= n1 || z >= n2) continue;
      size_t w = v + off[k];
      if (lab[w]) continue;
      lab[w] = 3;
      queue[nq++] = (uint32_t)w;
    }
  }
  free(queue);
  queue = NULL;
  /* the histograms' range: the graph's values */
  double vmin = INFINITY, vmax = -INFINITY, me = 0, me2 = 0;
  for (size_t v = 0; v < N; v++) {
    if (lab[v] == 1) me += s[v], me2 += (double)s[v] * s[v];
    if (lab[v] == 1 || lab[v] == 3) vmin = fmin(vmin, s[v]), vmax = fmax(vmax, s[v]);
  }
  me /= nb;
  const double range = vmax - vmin, bw = range > 0 ? range / HIST_BINS : 1;
  /* sigma of B_pq: the noise of the (smoothed) image, its s.d. in the ball; at least a bin (a
   * noiseless image) */
  const double sig_n = fmax(sqrt(fmax(0, me2 / nb - me * me)), fmax(bw, 1e-6)), two_s2 = 2 * sig_n * sig_n;
  /* the box: the graph's bounding box and a frame of non-nodes (gcut_graph's faces) */
  int bd[3], bl[3];
  for (int a = 0; a < 3; a++) bl[a] = lo[a] - 1, bd[a] = hi[a] - lo[a] + 3;
  g.dim[0] = bd[0], g.dim[1] = bd[1], g.dim[2] = bd[2];
  size_t M = vol_nvox3(bd);
  g.cap = malloc(M * K * sizeof(int32_t));
  g.cs = malloc(M * sizeof(int32_t));
  g.ct = malloc(M * sizeof(int32_t));
  side = calloc(M, 1);
  prev = malloc(M);
  cid = calloc(M, 1);
  if (p->local_mm > 0) mloc = malloc(sizeof(float) * M), wloc = malloc(sizeof(float) * M);
  if (p->star == GCUT_STAR_MULTI) dc = malloc(sizeof(float) * M);
  if (!g.cap || !g.cs || !g.ct || !side || !prev || !cid || (p->star == GCUT_STAR_MULTI && !dc) ||
      (p->local_mm > 0 && (!mloc || !wloc))) { rc = TP_ENOMEM; goto fail; }
#define BOX_LOOP(...)                                                                             \
  for (int z = 1; z < bd[2] - 1; z++)                                                             \
    for (int y = 1; y < bd[1] - 1; y++)                                                           \
      for (int x = 1; x < bd[0] - 1; x++) {                                                       \
        int ix = x + bl[0], iy = y + bl[1], iz = z + bl[2];                                       \
        size_t v = ((size_t)iz * n1 + iy) * n0 + ix, b = ((size_t)z * bd[1] + y) * bd[0] + x;     \
        if (lab[v] != 1 && lab[v] != 3) continue;                                                 \
        __VA_ARGS__                                                                               \
      }
  /* the organ's first model: the ball's mean and the s.d. of its unsmoothed values (the smoothed
   * ones' s.d. in a 3 mm ball is the noise left after smoothing, far below the organ's spread:
   * on the shared CT 3.5 against 16 HU over the spleen) */
  const double sd_min = p->raw_sd ? fmax(sd0, sig_n) : sig_n;
  double mo = me, so = sd_min;
  long long nodes = 0, flow = 0, naug = 0, norg = 0;
  double tflow = 0;
  int it, cut = 0, nc = 1, cen[GCUT_CENTRES_MAX][3] = {{seed[0], seed[1], seed[2]}};
  struct gcut_flow_stats fs = {0};
  for (int stage = 0; stage < (p->star == GCUT_STAR_MULTI ? 2 : 1); stage++) {
    if (stage) {
      /* the centres (Gulshan et al. 2010, section 2.2: a star about several centres, each
       * voxel's line to its nearest one): the seed, then by farthest-point sampling the deepest
       * parts of the last cut, each voxel of it at least centre_depth_mm inside being a
       * candidate, the one farthest from the centres so far taken while that is at least
       * centre_gap_mm. They lie inside the seed's star cut, so each one's star adds the organ's
       * parts seen from there and not from the seed (the concavities) */
      float *d2 = (float *)g.cap; /* the graph's arcs: free until the next cut is built */
      if ((rc = organ_edt2(side, bd, sp, d2))) goto fail;
      const double dep2 = p->centre_depth_mm * p->centre_depth_mm, gap2 = p->centre_gap_mm * p->centre_gap_mm;
      for (size_t b = 0; b < M; b++) dc[b] = INFINITY;
      for (int c = 0;; c++) {
        /* dc: squared mm to the nearest centre, cid its index; then the farthest candidate */
        size_t best = SIZE_MAX;
        double bestd = -1;
        BOX_LOOP({
          double q2 = 0;
          for (int a = 0; a < 3; a++) {
            double e = ((a ? a == 1 ? iy : iz : ix) - cen[c][a]) * sp[a];
            q2 += e * e;
          }
          if (q2 < dc[b]) dc[b] = (float)q2, cid[b] = (uint8_t)c;
          if (side[b] && d2[b] >= dep2 && dc[b] > bestd) bestd = dc[b], best = b;
        })
        if (nc >= p->centres_max || best == SIZE_MAX || bestd < gap2) break;
        cen[nc][0] = (int)(best % bd[0]) + bl[0];
        cen[nc][1] = (int)(best / bd[0] % bd[1]) + bl[1];
        cen[nc][2] = (int)(best / ((size_t)bd[0] * bd[1])) + bl[2];
        nc++;
      }
      if (nc == 1) break; /* no centre besides the seed: the cut stands */
    }
  for (it = 0; it < p->iters; it++) {
    /* the models, re-estimated after each cut (as GrabCut's, Rother et al. 2004): the organ's mean
     * and s.d. from the ball, then from the source side (the s.d. never under the ball's
     * unsmoothed s.d.: the cut's own side is the homogeneous part and would narrow the model
     * cut by cut); the background's histogram from the free voxels (the domain minus the ball),
     * then from the sink side */
    double hist[HIST_BINS] = {0}, dback[HIST_BINS], nh = 0, s1 = 0, s2 = 0, n1s = 0;
    BOX_LOOP({
      int organ = cut ? side[b] : lab[v] == 1;
      if (organ) {
        s1 += s[v], s2 += (double)s[v] * s[v], n1s++;
        continue;
      }
      int bi = (int)((s[v] - vmin) / bw);
      hist[bi < 0 ? 0 : bi >= HIST_BINS ? HIST_BINS - 1 : bi] += 1;
      nh++;
    })
    if (cut) mo = s1 / n1s, so = fmax(sqrt(fmax(0, s2 / n1s - mo * mo)), sd_min);
    double band_loc = 0;
    int local = cut && p->local_mm > 0 && p->model == GCUT_BAND;
    if (local) {
      /* the local model: the organ's mean about each voxel, the last cut's source side weighted
       * by a Gaussian of local_mm (a ratio of two smoothed fields), and the band's s.d. from the
       * residuals about it; where the side has no weight near (< 1e-3) the global mean */
      float *f2[2] = {mloc, wloc};
      memset(mloc, 0, sizeof(float) * M);
      memset(wloc, 0, sizeof(float) * M);
      BOX_LOOP({
        mloc[b] = side[b] ? s[v] : 0;
        wloc[b] = side[b];
      })
      struct gauss_kernel gk[3];
      for (int a = 0; a < 3; a++)
        if ((rc = gauss_kernel_make(bd[a] >= 8 ? p->local_mm / sp[a] : 0, 3.0, &gk[a]))) goto fail;
      if ((rc = gauss_smooth(f2, 2, bd, gk, p->nthreads))) goto fail;
      double r2 = 0;
      BOX_LOOP({
        mloc[b] = wloc[b] > 1e-3f ? mloc[b] / wloc[b] : (float)mo;
        if (side[b]) r2 += (s[v] - mloc[b]) * (s[v] - mloc[b]);
      })
      band_loc = fmax(p->band_k * fmax(sqrt(r2 / n1s), sig_n), p->min_tol);
    }
    for (int i = 0; i < HIST_BINS; i++) /* Laplace's rule: one count per bin, so no bin has Pr 0 */
      dback[i] = -log((hist[i] + 1) / (nh + HIST_BINS) / bw);
    const double lnorm = log(so * sqrt(2 * M_PI)), two_o2 = 2 * so * so, band = fmax(p->band_k * so, p->min_tol);
    memset(g.cap, 0, M * K * sizeof(int32_t));
    memset(g.cs, 0, M * sizeof(int32_t));
    memset(g.ct, 0, M * sizeof(int32_t));
    nodes = 0;
    BOX_LOOP({
      nodes++;
      int64_t cs = 0, ct = 0;
      /* n-links B_pq; one to a background seed is the sink's t-link (the seed's label is fixed) */
      for (int k = 0; k < K; k++) {
        int qx = ix + dir[k][0], qy = iy + dir[k][1], qz = iz + dir[k][2];
        if (qx < 0 || qy < 0 || qz < 0 || qx >= n0 || qy >= n1 || qz >= n2) continue; /* a free face */
        size_t q = v + off[k];
        double dI = s[v] - s[q];
        int32_t w = (int32_t)lround(GCUT_SCALE * exp(-dI * dI / two_s2) * wdist[k]);
        if (lab[q] == 2) ct += w;
        else g.cap[b * K + k] = w;
      }
      if (p->star != GCUT_STAR_NONE) {
        /* the star-shape prior (Veksler 2008): p in the organ => its neighbour q on the line
         * towards its centre c (the seed, or the nearest centre) too, an infinite arc p -> q
         * (lines stay lines in index space, so the step is taken there); with 6 neighbours the
         * step is along the line's major axis */
        const int *c = cen[cid[b]];
        int t[3] = {c[0] - ix, c[1] - iy, c[2] - iz}, d[3] = {0, 0, 0};
        int tm = abs(t[0]) > abs(t[1]) ? (abs(t[0]) >= abs(t[2]) ? 0 : 2) : (abs(t[1]) >= abs(t[2]) ? 1 : 2);
        if (t[tm]) {
          if (K == 6) d[tm] = t[tm] > 0 ? 1 : -1;
          else
            for (int a = 0; a < 3; a++) d[a] = (int)lround((double)t[a] / abs(t[tm]));
          int k = dix[(d[2] + 1) * 9 + (d[1] + 1) * 3 + d[0] + 1];
          size_t q = v + off[k];
          if (lab[q] == 2) ct += HARD;
          else g.cap[b * K + k] = HARD;
        }
      }
      if (lab[v] == 1) {
        cs = HARD;
      } else {
        /* dd = D_p(organ) - D_p(background): only the difference matters */
        double x0 = s[v], dd;
        if (p->model == GCUT_BAND) {
          dd = local ? (fabs(x0 - mloc[b]) <= band_loc ? -1 : 1) : fabs(x0 - mo) <= band ? -1 : 1;
        } else { /* -ln of the organ's Gaussian and of the background's histogram */
          int bi = (int)((x0 - vmin) / bw);
          bi = bi < 0 ? 0 : bi >= HIST_BINS ? HIST_BINS - 1 : bi;
          dd = fmax(-D_MAX, fmin(D_MAX, (x0 - mo) * (x0 - mo) / two_o2 + lnorm - dback[bi]));
        }
        int64_t tl = llround(p->lambda * GCUT_SCALE * fabs(dd));
        if (dd > 0) ct += tl; /* the organ is the less likely: p on the source side costs tl */
        else cs += tl;
      }
      g.cs[b] = (int32_t)(cs > HARD ? HARD : cs);
      g.ct[b] = (int32_t)(ct > HARD ? HARD : ct);
    })
    memcpy(prev, side, M);
    double ta = clock_now();
    if ((rc = gcut_maxflow(&g, side, &flow, &fs, err, errlen))) goto fail;
    tflow += clock_now() - ta;
    naug += fs.augmentations;
    long long changed = 0;
    norg = 0;
    for (size_t b = 0; b < M; b++) changed += side[b] != prev[b], norg += side[b];
    cut++;
    if (it && changed <= norg / 1000) break; /* stable: a 0.1 % change */
  }
  }
#undef BOX_LOOP
  double t2 = clock_now(), t1 = t2 - tflow;
  if ((rc = mask_alloc(out, img->dim))) goto fail;
  vol_mat_copy(out->ijk_to_lps, img->ijk_to_lps);
  for (int z = 1; z < bd[2] - 1; z++)
    for (int y = 1; y < bd[1] - 1; y++)
      for (int x = 1; x < bd[0] - 1; x++) {
        size_t b = ((size_t)z * bd[1] + y) * bd[0] + x;
        if (side[b]) out->data[((size_t)(z + bl[2]) * n1 + (y + bl[1])) * n0 + (x + bl[0])] = 1;
      }
  if (st) {
    st->flow = (double)flow / GCUT_SCALE;
    st->source_seeds = nb;
    st->sink_seeds = nbg;
    st->nodes = nodes;
    for (int a = 0; a < 3; a++) st->box_lo[a] = lo[a], st->box_hi[a] = hi[a];
    st->seed_mean = me;
    st->seed_sd = sd0;
    st->organ_mean = mo;
    st->organ_sd = so;
    st->augmentations = naug;
    st->iterations = cut;
    st->centres = nc;
    st->graph_bytes = M * (K * sizeof(int32_t) + 2 * sizeof(int32_t) + 2) + fs.bytes; /* + side, prev */
    st->seconds_build = t1 - t0;
    st->seconds_flow = t2 - t1;
  }
  rc = norg ? 0 : tp_fail(err, errlen, TP_EEMPTY, "graphcut: empty cut");
  if (rc) mask_free(out);
fail:
  free(s);
  free(lab);
  free(queue);
  free(side);
  free(prev);
  free(cid);
  free(dc);
  free(mloc);
  free(wloc);
  free(g.cap);
  free(g.cs);
  free(g.ct);
  return rc;
}
