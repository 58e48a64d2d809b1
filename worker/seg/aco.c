/* aco: the improved ant-colony pixel clustering (see aco.h; the paper's eqs. 3-12).
 *
 * DESIGN
 * Features. Voxel v's ant carries X_v = (grey x_v, gradient magnitude g_v, window mean m_v), all
 * divided by the domain's grey range R (grey and mean also shifted by its minimum), so that one
 * radius serves the three. g is the central-difference gradient in voxel units (a neighbour
 * outside the grid or the domain stands in as the centre value). m is the 3x3x3 window's mean
 * weighted by the window similarity of eq. 12, s(v, y) = exp(-(x_y - x_v)^2 / (2 h^2)), over the
 * window's domain voxels, h = sim_h x the noise's s.d. (the median absolute difference of
 * x-neighbours / sqrt 2 x 1.4826): a plain mean blurs the thin cortex with its neighbours, the
 * weighted one averages the voxels like v only, and h follows the image's noise.
 *
 * The colony (eqs. 3-8). d_ij = sqrt(sum_k p_k (X_ik - C_jk)^2) (eq. 3) to cluster centre C_j;
 * the cluster radius r is half the smallest distance between two centres (the paper leaves r
 * unstated: this makes an ant within r of at most one centre); the first pheromone tau_ij = 1 if
 * d_ij <= r else 0 (eq. 4); each ant picks cluster j with p_ij = W(tau_ij) eta_ij^beta /
 * sum_s W(tau_is) eta_is^beta (eq. 5, eta = r / d, tau^alpha replaced by the weighting W of eq.
 * 9 with exponent alpha); then tau_ij <- (1 - rho) tau_ij + delta tau_ij (eq. 6), delta tau_ij the
 * sum over the ants that chose j of their release (eq. 7), 1 when d_ij <= r and 0 otherwise (eq.
 * 8; per ant of the group, so tau is at most 1 / rho); and the centres move to the mean features
 * of the ants that chose them (the guiding function: eta draws an ant to the centres, and the
 * centres follow their ants). Ants with the same quantised features (128 grey x 128 mean x 16
 * gradient bins) see the same probabilities, so they are one group on the joint feature
 * histogram with its exact mean features: each ant still draws its own choice, but distances and
 * pheromone are per group, and an iteration costs one draw per voxel. Centres start at the mean
 * features of the k grey-quantile bands; the colony stops when no centre moves more than tol, at
 * most max_iter iterations. Its answer for a group: the most probable cluster.
 *
 * The walk (eqs. 9-11). Each ant (one per domain voxel, or every s-th when the domain holds more
 * than ACO_MAX_ANTS, its release times s) starts at its voxel with its colony class j and takes
 * walk_steps steps to one of the 26 neighbours y in the domain, with probability proportional to
 *   W(sigma_j(y)) * w(dtheta) * G_j(y),
 * W(sigma) = (1 + sigma / (1 + delta sigma))^beta_W (eq. 9: beta_W the sensitivity, 1/delta the
 * sensory capacity; Chialvo and Millonas' weighting), w(dtheta) the direction inertia of eq. 10
 * (1, 1/2, 1/4, 1/12, 1/20 for a turn of 0, 45, 90, 135, 180 degrees, the angle between the last
 * step and the next one rounded to 45; no turn is weighed on the first step), G_j(y) the guide
 * toward the class's centre on the grid (the fraction of y's 3x3x3 domain window within r of
 * centre j: it keeps an ant in windows like its class). At y the ant lays the release amount of
 * eq. 11, T = eta_T + p_T G_j(y), on its class's grid pheromone sigma_j; every step sigma
 * evaporates by walk_rho. The walk's constants (beta_W 3.5, delta 0.2, eta_T 0.07, p_T 1.26,
 * walk_rho 0.015) are Ramos and Almeida's (2000) for this swarm; the paper does not state its own.
 * Labels: voxel v takes the most probable cluster of eq. 5 with the walk's pheromone,
 * argmax_j W(sigma_j(v))^spatial (r / d_vj)^beta, with its own (not quantised) features.
 *
 * Determinism. Every random number comes from splitmix64 keyed by (seed, iteration, group) in
 * the colony and by (seed, ant, step) in the walk, so no draw depends on the order of others; the
 * walk's ants read the weights of the step's start and add their releases as fixed-point integers
 * (atomic; integer addition does not depend on the order), so the labels do not depend on the
 * thread count. The colony runs on one thread (its work is one draw per voxel per iteration). */
#include "aco.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "nbhd.h"
#include "tp_err.h"
#include "tpool.h"

#define ACO_MAXK 8
#define ACO_BG 128          /* the feature histogram: grey bins */
#define ACO_BM 128          /* neighbourhood-mean bins */
#define ACO_BD 16           /* gradient bins */
#define ACO_MAX_ANTS (1u << 22)
#define ACO_FIX 1024.0      /* grid pheromone units per 1 of release */

void aco_params_default(struct aco_params *p)
{
  memset(p, 0, sizeof *p);
  p->k = 3;
  p->seed = 1;
  p->weight[0] = 0.4;
  p->weight[1] = 0.1;
  p->weight[2] = 0.5;
  p->beta = 8;
  p->w_beta = 3.5;
  p->alpha = 0.5;
  p->w_delta = 0.2;
  p->rho = 0.5;
  p->max_iter = 50;
  p->tol = 1e-3;
  p->walk_steps = 5;
  p->walk_rho = 0.015;
  p->release_eta = 0.07;
  p->release_p = 1.26;
  p->spatial = 0.25;
  p->sim_h = 1.5;
}

/* splitmix64 (Steele, Lea and Flood 2014): the step and the finaliser */
static uint64_t mix64(uint64_t z)
{
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

static double next_unif(uint64_t *s)
{
  *s += 0x9E3779B97F4A7C15ull;
  return (double)(mix64(*s) >> 11) * 0x1.0p-53;
}

static uint64_t key(uint64_t seed, uint64_t a, uint64_t b)
{
  return mix64(mix64(seed * 0x9E3779B97F4A7C15ull + a) ^ (b * 0xD1B54A32D192ED03ull + 0x632BE59BD9B4E019ull));
}

/* eq. 9 */
static double pher_w(double sigma, double beta, double delta)
{
  return pow(1 + sigma / (1 + delta * sigma), beta);
}

struct ctx {
  const float *x;               /* grey values, the grid */
  const uint8_t *in;            /* domain, the grid */
  int dim[3], K;
  size_t N;
  float *mean, *grad;           /* features (grey units), the grid */
  double mn, R;                 /* grey minimum and range of the domain */
  double h2inv;                 /* 1 / (2 h^2) of eq. 12's window similarity; 0 = plain mean */
  double w[3];                  /* p_k, summing to 1 */
  double c[ACO_MAXK][3];        /* centres, feature units */
  double r;                     /* cluster radius (eq. 4) */
  double beta, alpha, wb, wd, spatial;
  /* the walk */
  uint8_t *guide;               /* G_j(v) * 255, K planes of N */
  uint8_t *near;                /* bit j: d(X_v, C_j) <= r */
  uint32_t *sig;                /* grid pheromone, K planes of N, ACO_FIX units */
  float *wgt;                   /* W(sigma_j) * G_j per voxel, K planes; 0 outside the domain */
  double evap, rel_eta, rel_p, rel_scale;
  uint32_t *pos;                /* ants: voxel */
  uint8_t *dir, *cls;           /* last step (26 = none) and class */
  size_t nants;
  int step;
  uint64_t seed;
  int off[26][3];
  double inertia[27][26];       /* eq. 10: [last step][next step] */
  uint8_t *out;
  int rank[ACO_MAXK];
};

/* eq. 3 */
static double dist(const double w[3], const double a[3], const double b[3])
{
  double s = 0;
  for (int k = 0; k < 3; k++) s += w[k] * (a[k] - b[k]) * (a[k] - b[k]);
  return sqrt(s);
}

static void voxel_features(const struct ctx *C, size_t v, double X[3])
{
  X[0] = (C->x[v] - C->mn) / C->R;
  X[1] = C->grad[v] / C->R;
  X[2] = (C->mean[v] - C->mn) / C->R;
}

/* the noise's standard deviation: the median absolute difference of x-neighbours in the domain
 * (robust to the edges between tissues) over sqrt 2, times 1.4826 for a Gaussian */
static double noise_sd(const struct ctx *C)
{
  enum { NB = 4096 };
  size_t h[NB] = {0}, n = 0;
  for (size_t i = 0; i + 1 < C->N; i++) {
    if (!C->in[i] || !C->in[i + 1] || (i + 1) % C->dim[0] == 0) continue;
    int b = (int)(fabs(C->x[i + 1] - C->x[i]) / C->R * NB);
    h[b < NB ? b : NB - 1]++;
    n++;
  }
  size_t acc = 0;
  for (int b = 0; b < NB; b++) {
    acc += h[b];
    if (2 * acc >= n && n) return 1.4826 * (b + 0.5) / NB * C->R / sqrt(2.0);
  }
  return 0;
}

static void slab(int n2, int t, int nt, int *zlo, int *zhi)
{
  *zlo = (int)((long long)n2 * t / nt);
  *zhi = (int)((long long)n2 * (t + 1) / nt);
}

/* the features: window mean and gradient magnitude */
static void pass_features(void *arg, int t, int nt)
{
  struct ctx *C = arg;
  int n0 = C->dim[0], n1 = C->dim[1], n2 = C->dim[2], zlo, zhi;
  slab(n2, t, nt, &zlo, &zhi);
  for (int z = zlo; z < zhi; z++)
    for (int y = 0; y < n1; y++)
      for (int x = 0; x < n0; x++) {
        size_t i = ((size_t)z * n1 + y) * n0 + x;
        if (!C->in[i]) continue;
        double s = 0, n = 0;
        size_t nb[27];
        int nn = nbhd_window27(C->dim, C->in, x, y, z, nb, NULL);
        for (int k = 0; k < nn; k++) {
          size_t j = nb[k];
          /* eq. 12: each window voxel weighs by its similarity to the centre voxel */
          double q = C->x[j] - C->x[i], w = C->h2inv > 0 ? exp(-q * q * C->h2inv) : 1;
          s += w * C->x[j];
          n += w;
        }
        C->mean[i] = (float)(s / n);
        int p[3] = {x, y, z};
        size_t stride[3] = {1, (size_t)n0, (size_t)n0 * n1};
        double g2 = 0;
        for (int a = 0; a < 3; a++) {
          double hi = C->x[i], lo = C->x[i];
          if (p[a] + 1 < C->dim[a] && C->in[i + stride[a]]) hi = C->x[i + stride[a]];
          if (p[a] > 0 && C->in[i - stride[a]]) lo = C->x[i - stride[a]];
          g2 += 0.25 * (hi - lo) * (hi - lo);
        }
        C->grad[i] = (float)sqrt(g2);
      }
}

/* which centres each voxel is within r of, for the guide */
static void pass_near(void *arg, int t, int nt)
{
  struct ctx *C = arg;
  int zlo, zhi;
  slab(C->dim[2], t, nt, &zlo, &zhi);
  size_t plane = (size_t)C->dim[0] * C->dim[1];
  for (size_t i = zlo * plane; i < zhi * plane; i++) {
    C->near[i] = 0;
    if (!C->in[i]) continue;
    double X[3];
    voxel_features(C, i, X);
    for (int j = 0; j < C->K; j++)
      if (dist(C->w, X, C->c[j]) <= C->r) C->near[i] |= (uint8_t)(1u << j);
  }
}

/* the walk's guide G_j(v): the fraction of v's 3x3x3 domain window within r of centre j */
static void pass_guide(void *arg, int t, int nt)
{
  struct ctx *C = arg;
  int n0 = C->dim[0], n1 = C->dim[1], n2 = C->dim[2], zlo, zhi, K = C->K;
  slab(n2, t, nt, &zlo, &zhi);
  for (int z = zlo; z < zhi; z++)
    for (int y = 0; y < n1; y++)
      for (int x = 0; x < n0; x++) {
        size_t i = ((size_t)z * n1 + y) * n0 + x;
        for (int j = 0; j < K; j++) C->guide[(size_t)j * C->N + i] = 0;
        if (!C->in[i]) continue;
        int cnt[ACO_MAXK] = {0};
        size_t nb[27];
        int n = nbhd_window27(C->dim, C->in, x, y, z, nb, NULL);
        for (int k = 0; k < n; k++)
          for (int j = 0; j < K; j++) cnt[j] += C->near[nb[k]] >> j & 1;
        for (int j = 0; j < K; j++) C->guide[(size_t)j * C->N + i] = (uint8_t)((255 * cnt[j] + n / 2) / n);
      }
}

/* the step's start: evaporation, then the move weights W(sigma_j) G_j (eq. 9, the guide) */
static void pass_weights(void *arg, int t, int nt)
{
  struct ctx *C = arg;
  int zlo, zhi;
  slab(C->dim[2], t, nt, &zlo, &zhi);
  size_t plane = (size_t)C->dim[0] * C->dim[1];
  for (int j = 0; j < C->K; j++) {
    uint32_t *sg = C->sig + (size_t)j * C->N;
    float *wg = C->wgt + (size_t)j * C->N;
    const uint8_t *sm = C->guide + (size_t)j * C->N;
    for (size_t i = zlo * plane; i < zhi * plane; i++) {
      if (!C->in[i]) { wg[i] = 0; continue; }
      sg[i] = (uint32_t)(sg[i] * C->evap);
      wg[i] = (float)(pher_w(sg[i] / ACO_FIX, C->wb, C->wd) * (sm[i] / 255.0));
    }
  }
}

/* one step of every ant in this share: choose by eqs. 9, 10 and the guide; lay eq. 11's release */
static void pass_ants(void *arg, int t, int nt)
{
  struct ctx *C = arg;
  size_t a0 = C->nants * t / nt, a1 = C->nants * (t + 1) / nt;
  int n0 = C->dim[0], n1 = C->dim[1], n2 = C->dim[2];
  for (size_t a = a0; a < a1; a++) {
    size_t v = C->pos[a];
    int j = C->cls[a], x = (int)(v % n0), y = (int)(v / n0 % n1), z = (int)(v / ((size_t)n0 * n1));
    const float *wg = C->wgt + (size_t)j * C->N;
    double cum[26], tot = 0;
    size_t nb[26];
    for (int o = 0; o < 26; o++) {
      int xx = x + C->off[o][0], yy = y + C->off[o][1], zz = z + C->off[o][2];
      cum[o] = tot;
      nb[o] = 0;
      if (xx < 0 || yy < 0 || zz < 0 || xx >= n0 || yy >= n1 || zz >= n2) continue;
      nb[o] = ((size_t)zz * n1 + yy) * n0 + xx;
      tot += wg[nb[o]] * C->inertia[C->dir[a]][o];
      cum[o] = tot;
    }
    if (!(tot > 0)) continue; /* no neighbour like its class: the ant stays and lays nothing */
    uint64_t s = key(C->seed, a, (uint64_t)C->step + 1);
    double u = next_unif(&s) * tot;
    int o = 0;
    while (o < 25 && !(u < cum[o])) o++;
    while (o > 0 && cum[o] == cum[o - 1]) o--; /* a neighbour of weight > 0, whatever the rounding */
    C->pos[a] = (uint32_t)nb[o];
    C->dir[a] = (uint8_t)o;
    /* eq. 11 */
    double T = (C->rel_eta + C->rel_p * C->guide[(size_t)j * C->N + nb[o]] / 255.0) * C->rel_scale;
    __atomic_fetch_add(&C->sig[(size_t)j * C->N + nb[o]], (uint32_t)lround(T * ACO_FIX), __ATOMIC_RELAXED);
  }
}

/* the labels: eq. 5's most probable cluster with the walk's pheromone */
static void pass_label(void *arg, int t, int nt)
{
  struct ctx *C = arg;
  int zlo, zhi;
  slab(C->dim[2], t, nt, &zlo, &zhi);
  size_t plane = (size_t)C->dim[0] * C->dim[1];
  for (size_t i = zlo * plane; i < zhi * plane; i++) {
    if (!C->in[i]) continue;
    double X[3], best = -DBL_MAX;
    int bj = 0;
    voxel_features(C, i, X);
    for (int j = 0; j < C->K; j++) {
      double d = fmax(dist(C->w, X, C->c[j]), 1e-9 * C->r);
      double sc = C->beta * log(C->r / d);
      if (C->spatial > 0) {
        double sg = C->sig[(size_t)j * C->N + i] / ACO_FIX;
        sc += C->spatial * C->wb * log(1 + sg / (1 + C->wd * sg)); /* log W (eq. 9) */
      }
      if (sc > best) best = sc, bj = j;
    }
    C->out[i] = (uint8_t)(C->rank[bj] + 1);
  }
}

static double radius(const struct ctx *C)
{
  double r = DBL_MAX;
  for (int a = 0; a < C->K; a++)
    for (int b = a + 1; b < C->K; b++) r = fmin(r, 0.5 * dist(C->w, C->c[a], C->c[b]));
  return fmax(r, 1e-6);
}

/* eq. 5's unnormalised probabilities of one group */
static void trans(const struct ctx *C, const double X[3], const double *tau, double q[ACO_MAXK], double d[ACO_MAXK])
{
  for (int j = 0; j < C->K; j++) {
    d[j] = dist(C->w, X, C->c[j]);
    double eta = C->r / fmax(d[j], 1e-9 * C->r);
    q[j] = pher_w(tau[j], C->alpha, C->wd) * (C->beta == 2 ? eta * eta : pow(eta, C->beta));
  }
}

int aco_segment(const struct volume *img, const struct mask *domain, const struct aco_params *p,
                struct mask *out, struct aco_result *res, char *err, size_t errlen)
{
  struct ctx C;
  memset(&C, 0, sizeof C);
  memset(out, 0, sizeof *out);
  uint8_t *in = NULL, *lab1 = NULL;
  int32_t *cell_of = NULL;
  double *cnt = NULL, *X = NULL, *tau = NULL;
  int rc, K = p->k, it = 0;
  if (!img->data || K < 2 || K > ACO_MAXK || p->max_iter < 1 || p->walk_steps < 0 || !(p->rho > 0 && p->rho <= 1) ||
      !(p->beta > 0) || !(p->w_beta >= 0) || !(p->alpha >= 0) || !(p->sim_h >= 0) || !(p->w_delta >= 0) || !(p->walk_rho >= 0 && p->walk_rho < 1) ||
      !(p->spatial >= 0) || !(p->release_eta >= 0) || !(p->release_p >= 0) ||
      !(p->weight[0] >= 0 && p->weight[1] >= 0 && p->weight[2] >= 0 && p->weight[0] + p->weight[1] + p->weight[2] > 0))
    return tp_fail(err, errlen, TP_EINVAL, "aco: invalid parameters");
  size_t N = vol_nvox3(img->dim), ndom = 0;
  if (N > UINT32_MAX) return tp_fail(err, errlen, TP_EINVAL, "aco: volume too large (%zu voxels)", N);
  C.x = img->data;
  memcpy(C.dim, img->dim, sizeof C.dim);
  C.N = N;
  C.K = K;
  double ws = p->weight[0] + p->weight[1] + p->weight[2];
  for (int k = 0; k < 3; k++) C.w[k] = p->weight[k] / ws;
  C.beta = p->beta;
  C.wb = p->w_beta;
  C.alpha = p->alpha;
  C.wd = p->w_delta;
  C.spatial = p->spatial;
  C.seed = p->seed;
  in = malloc(N);
  C.mean = malloc(sizeof(float) * N);
  C.grad = malloc(sizeof(float) * N);
  cell_of = malloc(sizeof(int32_t) * ACO_BG * ACO_BM * ACO_BD);
  if (!in || !C.mean || !C.grad || !cell_of) { rc = TP_ENOMEM; goto fail; }
  double mn = DBL_MAX, mx = -DBL_MAX;
  for (size_t i = 0; i < N; i++) {
    in[i] = !domain || domain->data[i];
    if (!in[i]) continue;
    ndom++;
    mn = fmin(mn, img->data[i]);
    mx = fmax(mx, img->data[i]);
  }
  if (!ndom) { rc = tp_fail(err, errlen, TP_EEMPTY, "aco: empty domain"); goto fail; }
  C.in = in;
  C.mn = mn;
  C.R = mx > mn ? mx - mn : 1.0;
  int nt = p->nthreads > 0 ? p->nthreads : tpool_default_threads();
  if (nt > img->dim[2]) nt = img->dim[2];
  if (nt < 1) nt = 1;
  double sd = 0, h = 0;
  if (p->sim_h > 0) {
    sd = noise_sd(&C);
    h = p->sim_h * sd;
    C.h2inv = h > 0 ? 1 / (2 * h * h) : 0;
  }
  tpool_run(nt, pass_features, &C);

  /* ---- the colony on the joint feature histogram (eqs. 3-8) ---- */
  double gs = 0;
  for (size_t i = 0; i < N; i++)
    if (in[i]) gs += C.grad[i];
  gs = 4 * gs / ndom / C.R; /* the gradient bins span 0..4 x the mean gradient */
  if (!(gs > 0)) gs = 1;
  for (int c = 0; c < ACO_BG * ACO_BM * ACO_BD; c++) cell_of[c] = -1;
  size_t ncell = 0, cap = 4096;
  cnt = malloc(sizeof(double) * cap);
  X = malloc(sizeof(double) * 3 * cap);
  if (!cnt || !X) { rc = TP_ENOMEM; goto fail; }
#define BIN(val, n) ((val) < 0 ? 0 : (val) >= 1 ? (n) - 1 : (int)((val) * (n)))
  for (size_t i = 0; i < N; i++) {
    if (!in[i]) continue;
    double f[3];
    voxel_features(&C, i, f);
    int c = (BIN(f[0], ACO_BG) * ACO_BM + BIN(f[2], ACO_BM)) * ACO_BD + BIN(f[1] / gs, ACO_BD);
    if (cell_of[c] < 0) {
      if (ncell == cap) {
        cap *= 2;
        double *a = realloc(cnt, sizeof(double) * cap), *b = a ? realloc(X, sizeof(double) * 3 * cap) : NULL;
        if (a) cnt = a;
        if (b) X = b;
        if (!a || !b) { rc = TP_ENOMEM; goto fail; }
      }
      cell_of[c] = (int32_t)ncell;
      cnt[ncell] = 0;
      X[3 * ncell] = X[3 * ncell + 1] = X[3 * ncell + 2] = 0;
      ncell++;
    }
    size_t g = (size_t)cell_of[c];
    cnt[g] += 1;
    for (int k = 0; k < 3; k++) X[3 * g + k] += f[k];
  }
  for (size_t g = 0; g < ncell; g++)
    for (int k = 0; k < 3; k++) X[3 * g + k] /= cnt[g];
  /* start: the mean features of the k grey-quantile bands (the grey bins' cumulative counts) */
  {
    double hb[ACO_BG] = {0}, below[ACO_BG], acc = 0;
    for (size_t g = 0; g < ncell; g++) hb[BIN(X[3 * g], ACO_BG)] += cnt[g];
    for (int b = 0; b < ACO_BG; b++) below[b] = acc, acc += hb[b];
    double sum[ACO_MAXK][3] = {{0}}, sn[ACO_MAXK] = {0};
    for (size_t g = 0; g < ncell; g++) {
      int b = BIN(X[3 * g], ACO_BG), band = (int)((below[b] + 0.5 * hb[b]) / ndom * K);
      if (band >= K) band = K - 1;
      sn[band] += cnt[g];
      for (int k = 0; k < 3; k++) sum[band][k] += cnt[g] * X[3 * g + k];
    }
    for (int j = 0; j < K; j++)
      for (int k = 0; k < 3; k++)
        C.c[j][k] = sn[j] > 0 ? sum[j][k] / sn[j] : (k == 1 ? 0 : (j + 0.5) / K);
  }
  tau = calloc(ncell * K, sizeof *tau);
  lab1 = malloc(ncell);
  if (!tau || !lab1) { rc = TP_ENOMEM; goto fail; }
  int converged = 0;
  for (it = 0; it < p->max_iter; it++) {
    C.r = radius(&C);
    double num[ACO_MAXK][3] = {{0}}, den[ACO_MAXK] = {0};
    for (size_t g = 0; g < ncell; g++) {
      double q[ACO_MAXK], d[ACO_MAXK], *tg = tau + g * K;
      if (it == 0)
        for (int j = 0; j < K; j++) tg[j] = dist(C.w, X + 3 * g, C.c[j]) <= C.r; /* eq. 4 */
      trans(&C, X + 3 * g, tg, q, d);
      double tot = 0;
      for (int j = 0; j < K; j++) tot += q[j];
      long n = (long)cnt[g], chose[ACO_MAXK] = {0};
      uint64_t s = key(C.seed, (uint64_t)it, g);
      for (long a = 0; a < n; a++) {
        double u = next_unif(&s) * tot, c = 0;
        int j = 0;
        for (; j < K - 1; j++) {
          c += q[j];
          if (u < c) break;
        }
        chose[j]++;
      }
      for (int j = 0; j < K; j++) {
        /* eqs. 6-8: decay, then the release of the ants that chose j within the radius */
        tg[j] = (1 - p->rho) * tg[j] + (d[j] <= C.r ? (double)chose[j] / n : 0);
        for (int k = 0; k < 3; k++) num[j][k] += chose[j] * X[3 * g + k];
        den[j] += chose[j];
      }
    }
    double move = 0;
    for (int j = 0; j < K; j++)
      for (int k = 0; k < 3; k++) {
        double v = den[j] > 0 ? num[j][k] / den[j] : C.c[j][k];
        move = fmax(move, fabs(v - C.c[j][k]));
        C.c[j][k] = v;
      }
    if (move <= p->tol) { it++; converged = 1; break; }
  }
  C.r = radius(&C);
  for (size_t g = 0; g < ncell; g++) {
    double q[ACO_MAXK], d[ACO_MAXK];
    trans(&C, X + 3 * g, tau + g * K, q, d);
    int bj = 0;
    for (int j = 1; j < K; j++)
      if (q[j] > q[bj]) bj = j;
    lab1[g] = (uint8_t)bj;
  }
  /* ranks by the centres' grey value */
  for (int j = 0; j < K; j++) {
    C.rank[j] = 0;
    for (int l = 0; l < K; l++)
      if (C.c[l][0] < C.c[j][0] || (C.c[l][0] == C.c[j][0] && l < j)) C.rank[j]++;
  }
  if ((rc = mask_alloc(out, img->dim))) goto fail;
  vol_mat_copy(out->ijk_to_lps, img->ijk_to_lps);
  C.out = out->data;

  /* ---- the walk on the grid (eqs. 9-12) and the labels ---- */
  if (p->walk_steps == 0) {
    for (size_t i = 0; i < N; i++) {
      if (!in[i]) continue;
      double f[3];
      voxel_features(&C, i, f);
      int c = (BIN(f[0], ACO_BG) * ACO_BM + BIN(f[2], ACO_BM)) * ACO_BD + BIN(f[1] / gs, ACO_BD);
      out->data[i] = (uint8_t)(C.rank[lab1[cell_of[c]]] + 1);
    }
  } else {
    size_t stride = (ndom + ACO_MAX_ANTS - 1) / ACO_MAX_ANTS;
    C.nants = (ndom + stride - 1) / stride;
    C.near = malloc(N);
    C.guide = malloc((size_t)K * N);
    C.sig = calloc((size_t)K * N, sizeof(uint32_t));
    C.wgt = malloc(sizeof(float) * K * N);
    C.pos = malloc(sizeof(uint32_t) * C.nants);
    C.dir = malloc(C.nants);
    C.cls = malloc(C.nants);
    if (!C.near || !C.guide || !C.sig || !C.wgt || !C.pos || !C.dir || !C.cls) { rc = TP_ENOMEM; goto fail; }
    tpool_run(nt, pass_near, &C);
    tpool_run(nt, pass_guide, &C);
    size_t a = 0, d = 0;
    for (size_t i = 0; i < N && a < C.nants; i++) {
      if (!in[i]) continue;
      if (d++ % stride) continue;
      double f[3];
      voxel_features(&C, i, f);
      int c = (BIN(f[0], ACO_BG) * ACO_BM + BIN(f[2], ACO_BM)) * ACO_BD + BIN(f[1] / gs, ACO_BD);
      C.pos[a] = (uint32_t)i;
      C.dir[a] = 26;
      C.cls[a] = lab1[cell_of[c]];
      a++;
    }
    C.nants = a;
    /* eq. 10's direction inertia: Chialvo and Millonas' weights by the turn, rounded to 45 degrees */
    static const double turn_w[5] = {1, 1.0 / 2, 1.0 / 4, 1.0 / 12, 1.0 / 20};
    int o = 0;
    for (int dz = -1; dz <= 1; dz++)
      for (int dy = -1; dy <= 1; dy++)
        for (int dx = -1; dx <= 1; dx++)
          if (dx || dy || dz) C.off[o][0] = dx, C.off[o][1] = dy, C.off[o][2] = dz, o++;
    for (int u = 0; u < 26; u++)
      for (int v = 0; v < 26; v++) {
        double dot = 0, nu = 0, nv = 0;
        for (int k = 0; k < 3; k++) {
          dot += C.off[u][k] * C.off[v][k];
          nu += C.off[u][k] * C.off[u][k];
          nv += C.off[v][k] * C.off[v][k];
        }
        double th = acos(fmax(-1, fmin(1, dot / sqrt(nu * nv))));
        C.inertia[u][v] = turn_w[(int)lround(th / (M_PI / 4))];
      }
    for (int v = 0; v < 26; v++) C.inertia[26][v] = 1;
    C.evap = 1 - p->walk_rho;
    C.rel_eta = p->release_eta;
    C.rel_p = p->release_p;
    C.rel_scale = (double)stride;
    for (C.step = 0; C.step < p->walk_steps; C.step++) {
      tpool_run(nt, pass_weights, &C);
      tpool_run(nt, pass_ants, &C);
    }
    tpool_run(nt, pass_label, &C);
  }
#undef BIN
  if (res) {
    double g[ACO_MAXK];
    for (int j = 0; j < K; j++) g[C.rank[j]] = C.mn + C.c[j][0] * C.R;
    res->k = K;
    memcpy(res->centre, g, sizeof(double) * K);
    res->iterations = it;
    res->converged = converged;
    res->groups = ncell;
    res->radius = C.r;
    res->noise_sd = sd;
    res->window_h = C.h2inv > 0 ? h : 0;
    res->walk_steps = p->walk_steps;
    res->ants = p->walk_steps ? C.nants : 0;
  }
  rc = 0;
fail:
  if (rc) mask_free(out);
  free(in);
  free(lab1);
  free(cell_of);
  free(cnt);
  free(X);
  free(tau);
  free(C.mean);
  free(C.grad);
  free(C.near);
  free(C.guide);
  free(C.sig);
  free(C.wgt);
  free(C.pos);
  free(C.dir);
  free(C.cls);
  return rc;
}
