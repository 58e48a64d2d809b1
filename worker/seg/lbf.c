/* lbf: the LBF / RSF level-set engine (see lbf.h for the model, the bound and the rules).
 * Hand-written: this is the project's own craft.
 *
 * DESIGN. One iteration is five stages over a crop the caller chose:
 *   1. box  - H(phi_j) at every domain voxel, phase memberships M_p and M_p I summed into the fit
 *             grid's cells (the fine grid itself, or one coarser by 2 along axes where sigma >= 2);
 *             the last phase is the domain minus the others, so P - 1 phases are summed. In the
 *             two-phase engine the sums persist and only the x chunks of coarse rows where a
 *             voxel's H can have changed (|phi| < eps + shrink before or after) are recomputed,
 *             each cell from scratch in the same voxel order (the same float sums);
 *   2. fit  - K * (M_p I), K * M_p (one fused Gaussian call; with fit_shrink 0 the last phase by
 *             linearity from K * 1_dom and K * (1_dom I), smoothed once), the regularised local
 *             means f_p (eq. 23's f_1, f_2);
 *   3. err  - K * (1_dom f_p), K * (1_dom f_p^2) (a second fused call): e_p's three terms;
 *   4. step - at band voxels only: curvature, Laplacian (central differences over the steps h_a
 *             of lbf_grid_steps), the e_p interpolated back (trilinear),
 *             eq. 23 with tau(x) (eq. 24 or constant), clamp, count sign changes. In place: a
 *             plane's old values are copied before it is written (two plane buffers per thread
 *             and level set) and the planes next to a slab are snapshots taken before the stage,
 *             so every derivative reads the previous iterate (a Jacobi step, as with a second
 *             phi buffer). Per row, 64 x-chunk masks of the voxels off the clamp: a chunk whose
 *             row and 4 neighbour rows are at the clamp there (and in the next chunks) is skipped;
 *   5. test - the convergence rule over the last conv_window iterations: every sign change of
 *             stage 4 is recorded (per thread), and the tested phases' Dice between now and
 *             conv_window iterations ago follows incrementally (conv_step).
 * Every stage is split over threads by slabs (z, or coarse z), each output written by one thread
 * and every sum in a fixed order, so the result does not depend on the thread count; large
 * fields are allocated with transparent huge pages (lbf__alloc). The parameters' reasoning (lbf_params_default):
 * on intensities scaled to [0, 255] a GM/WM contrast of ~60 gives e-differences of ~3600, and
 * lambda = 0.002 keeps the data speed lambda delta e of order 1-5 per unit time, i.e. a front
 * moves about a voxel in a few to ten steps: a gradient flow, not a one-step threshold (0.006
 * converged no faster and lost 0.01 AOM on the 9 % noise phantom). nu keeps Li's ratio
 * nu / lambda = 0.001 * 255^2. Convergence: Dice >= 1 - 2e-3 over 10 iterations. */
/* -O3 for this file only (its loops are the engine's whole time, and -O3 runs them measurably
 * faster: docs/benchmarks.md): the same IEEE arithmetic in the same order (no fast-math,
 * -ffp-contract=off), so the masks are bit-identical to -O2's. */
#pragma GCC optimize("O3")
#include "clock.h"
#include "lbf.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>

#include "gauss.h"
#include "tp_err.h"
#include "tpool.h"

#define MAXP 4
#define MAXT 64
#define LUT_N 4096

void *lbf__alloc(size_t n, int zero)
{
  if (n >= ((size_t)8 << 20)) {
    /* 2 MB aligned and marked for transparent huge pages: a field of a 512x512x300 crop is
     * 190 MB, i.e. 46000 first-touch faults in 4 kB pages, against 95 in 2 MB ones */
    void *q = NULL;
    if (posix_memalign(&q, (size_t)2 << 20, n)) return NULL;
#ifdef MADV_HUGEPAGE
    madvise(q, n, MADV_HUGEPAGE);
#endif
    if (zero) memset(q, 0, n);
    return q;
  }
  return zero ? calloc(n, 1) : malloc(n);
}

void lbf_params_default(struct lbf_params *p)
{
  memset(p, 0, sizeof *p);
  p->sigma_mm = 3.0;
  p->lambda1 = p->lambda2 = 0.002;
  p->nu = 0.001 * 255.0 * 255.0 * 0.002;
  p->mu = 1.0;
  p->eps = 1.5;
  p->variable_step = 1;
  p->tau0 = 0; /* 0: the bound */
  p->max_iter = 300;
  p->conv_window = 10;
  p->conv_tol = 2e-3;
  p->band = 3.0;
  p->fit_prior = 0.005;
  p->coarse_fit = 1;
  p->nthreads = 0;
}

double lbf_heaviside(double x, double eps)
{
  if (x <= -eps) return 0.0;
  if (x >= eps) return 1.0;
  return 0.5 * (1.0 + x / eps + sin(M_PI * x / eps) / M_PI);
}

double lbf_delta(double x, double eps)
{
  if (x <= -eps || x >= eps) return 0.0;
  return (1.0 + cos(M_PI * x / eps)) / (2.0 * eps);
}

double lbf_tau_bound(const struct lbf_params *p, int ndim)
{
  double dmax = 1.0 / p->eps;
  double b = 1.0 / (2.0 * ndim * (p->mu + p->nu * dmax));
  return p->variable_step ? b / 3.0 : b;
}

double lbf_tau_bound_h(const struct lbf_params *p, const double h[3])
{
  double dmax = 1.0 / p->eps, s = 0;
  for (int a = 0; a < 3; a++) s += 1.0 / (h[a] * h[a]);
  double b = 1.0 / (2.0 * s * (p->mu + p->nu * dmax));
  return p->variable_step ? b / 3.0 : b;
}

void lbf_grid_steps(const struct volume *img, const struct lbf_params *p, double h[3])
{
  double sp[3], mn = 0;
  h[0] = h[1] = h[2] = 1.0;
  if (!p->spacing) return;
  vol_spacing(img->ijk_to_lps, sp);
  for (int a = 0; a < 3; a++)
    if (sp[a] > 0 && (mn == 0 || sp[a] < mn)) mn = sp[a];
  if (mn <= 0) return;
  for (int a = 0; a < 3; a++) {
    double r = sp[a] > 0 ? sp[a] / mn : 1.0;
    /* a spacing written with rounding (1.0000001 mm) is the finest one: the cubic grid keeps
     * the unit-step arithmetic exactly */
    h[a] = fabs(r - 1.0) < 1e-3 ? 1.0 : r;
  }
}

/* ---- initial phi ---- */

static void zrange(int n, int t, int nt, int *lo, int *hi)
{
  *lo = (int)((long long)n * t / nt);
  *hi = (int)((long long)n * (t + 1) / nt);
}

/* The layers of the initial phi, split over threads by z slabs: pass 0 marks the boundary
 * voxels (layer 0), pass l marks the unmarked voxels next to layer l - 1; each pass reads `cur`
 * and writes `nxt`, so no thread reads what another is writing. */
struct initj {
  const uint8_t *inside;
  const int *dim;
  const uint8_t *cur;
  uint8_t *nxt;
  int l;
  double band;
  float *phi;
};

static void init_pass(void *arg, int t, int nt)
{
  struct initj *J = arg;
  int n0 = J->dim[0], n1 = J->dim[1], n2 = J->dim[2], zlo, zhi;
  zrange(n2, t, nt, &zlo, &zhi);
  const uint8_t *inside = J->inside, *c = J->cur;
  for (int z = zlo; z < zhi; z++)
    for (int y = 0; y < n1; y++)
      for (int x = 0; x < n0; x++) {
        size_t v = ((size_t)z * n1 + y) * n0 + x;
        if (J->l == 0) {
          int in = inside[v] != 0, b = 0;
          if (x > 0 && (inside[v - 1] != 0) != in) b = 1;
          if (x < n0 - 1 && (inside[v + 1] != 0) != in) b = 1;
          if (y > 0 && (inside[v - n0] != 0) != in) b = 1;
          if (y < n1 - 1 && (inside[v + n0] != 0) != in) b = 1;
          if (z > 0 && (inside[v - (size_t)n0 * n1] != 0) != in) b = 1;
          if (z < n2 - 1 && (inside[v + (size_t)n0 * n1] != 0) != in) b = 1;
          J->nxt[v] = b ? 0 : 255;
          continue;
        }
        uint8_t o = c[v];
        if (o == 255) {
          int u = J->l - 1;
          if ((x > 0 && c[v - 1] == u) || (x < n0 - 1 && c[v + 1] == u) ||
              (y > 0 && c[v - n0] == u) || (y < n1 - 1 && c[v + n0] == u) ||
              (z > 0 && c[v - (size_t)n0 * n1] == u) || (z < n2 - 1 && c[v + (size_t)n0 * n1] == u))
            o = (uint8_t)J->l;
        }
        J->nxt[v] = o;
      }
}

static void init_final(void *arg, int t, int nt)
{
  struct initj *J = arg;
  int zlo, zhi;
  zrange(J->dim[2], t, nt, &zlo, &zhi);
  size_t plane = (size_t)J->dim[0] * J->dim[1];
  for (size_t v = (size_t)zlo * plane; v < (size_t)zhi * plane; v++) {
    double d = J->cur[v] == 255 ? J->band : J->cur[v] + 0.5;
    if (d > J->band) d = J->band;
    J->phi[v] = (float)(J->inside[v] ? d : -d);
  }
}

/* The start's distances with steps h (lbf__init_phi on a non-cubic grid), by z slabs like
 * init_pass: pass 0 gives a voxel with a face neighbour across the boundary h_a / 2 (the
 * smallest such axis a), else infinity; pass l the smallest of its own and each face neighbour's
 * plus that axis's step. A neighbour across the boundary never lowers it (both are boundary
 * voxels, and h_a / 2 + h_a exceeds the h_a / 2 the voxel has), so the sides need no check. */
struct initdj {
  const uint8_t *inside;
  const int *dim;
  const double *h;
  const float *cur;
  float *nxt;
  int l;
};

static void init_dpass(void *arg, int t, int nt)
{
  struct initdj *J = arg;
  int n0 = J->dim[0], n1 = J->dim[1], n2 = J->dim[2], zlo, zhi;
  zrange(n2, t, nt, &zlo, &zhi);
  size_t st[3] = {1, (size_t)n0, (size_t)n0 * n1};
  for (int z = zlo; z < zhi; z++)
    for (int y = 0; y < n1; y++)
      for (int x = 0; x < n0; x++) {
        size_t v = ((size_t)z * n1 + y) * n0 + x;
        int c[3] = {x, y, z};
        float d = J->l == 0 ? INFINITY : J->cur[v];
        for (int a = 0; a < 3; a++)
          for (int sgn = -1; sgn <= 1; sgn += 2) {
            int q = c[a] + sgn;
            if (q < 0 || q >= J->dim[a]) continue;
            size_t u = sgn < 0 ? v - st[a] : v + st[a];
            float du = J->l == 0 ? ((J->inside[u] != 0) != (J->inside[v] != 0) ? (float)(0.5 * J->h[a]) : INFINITY)
                                 : (float)(J->cur[u] + J->h[a]);
            if (du < d) d = du;
          }
        J->nxt[v] = d;
      }
}

static void init_phi_h(const uint8_t *inside, const int dim[3], const double h[3], double band, int nt,
                       float *phi)
{
  size_t N = vol_nvox3(dim);
  float *da = lbf__alloc(sizeof(float) * N, 0), *db = lbf__alloc(sizeof(float) * N, 0);
  if (!da || !db) { /* fall back to a binary step */
    free(da);
    free(db);
    for (size_t v = 0; v < N; v++) phi[v] = inside[v] ? (float)band : (float)-band;
    return;
  }
  double hmin = fmin(h[0], fmin(h[1], h[2]));
  int maxl = (int)ceil(band / hmin);
  struct initdj J = {inside, dim, h, da, db, 0};
  for (int l = 0; l <= maxl; l++) {
    J.l = l;
    tpool_run(nt, init_dpass, &J);
    float *tmp = (float *)J.cur;
    J.cur = J.nxt;
    J.nxt = tmp;
  }
  for (size_t v = 0; v < N; v++) {
    double d = J.cur[v] < band ? J.cur[v] : band;
    phi[v] = (float)(inside[v] ? d : -d);
  }
  free(da);
  free(db);
}

void lbf__init_phi(const uint8_t *inside, const int dim[3], const double h[3], double band,
                   int nthreads, float *phi)
{
  size_t N = vol_nvox3(dim);
  int nt = nthreads > 0 ? nthreads : tpool_default_threads();
  if (nt > dim[2]) nt = dim[2];
  if (nt < 1) nt = 1;
  if (h && (h[0] != 1.0 || h[1] != 1.0 || h[2] != 1.0)) {
    init_phi_h(inside, dim, h, band, nt, phi);
    return;
  }
  /* layer[v] = distance layer (0 = at the boundary), 255 = not reached yet */
  uint8_t *la = lbf__alloc(N, 0), *lb = lbf__alloc(N, 0);
  int maxl = (int)ceil(band);
  if (!la || !lb) { /* fall back to a binary step */
    free(la);
    free(lb);
    for (size_t v = 0; v < N; v++) phi[v] = inside[v] ? (float)band : (float)-band;
    return;
  }
  struct initj J = {inside, dim, la, lb, 0, band, phi};
  for (int l = 0; l <= maxl; l++) {
    J.l = l;
    tpool_run(nt, init_pass, &J);
    uint8_t *tmp = (uint8_t *)J.cur; /* the pass's output is the next one's input */
    J.cur = J.nxt;
    J.nxt = tmp;
  }
  tpool_run(nt, init_final, &J);
  free(la);
  free(lb);
}

/* ---- the engine ---- */

struct eng {
  int n[3];
  size_t N;
  const float *I;            /* scaled to [0, 255] */
  int ownI;                  /* I is the engine's copy (else img->data, p->img_scratch) */
  const uint8_t *dom;        /* NULL = all */
  int nls, P;
  float *phi[2];             /* the caller's, updated in place */
  float *pbuf;               /* stage 4: two old-plane buffers per thread and level set */
  float *snap;               /* stage 4: old planes next to each slab (lo - 1, hi) */
  uint64_t *runc[2];         /* per row (y, z): the x chunks (cw voxels) where some phi_j is not
                                at the clamp (current, next) */
  int rcur;
  uint64_t *rchg;            /* incremental box sums: per row, x chunks (cw voxels) changed */
  int cw;
  int incr, first;           /* incremental box sums (two-phase); the first box pass is full */
  double *psum;              /* stage 2a: per coarse plane, sum M_p I and sum M_p */
  int zcut[MAXT + 1];        /* stage 4's z slabs, equal shares of the domain's voxels */
  int ccut[MAXT + 1], ntc;   /* stage 1's coarse z slabs for ntc threads, likewise */
  int b2lo[3], b2hi[3];      /* this iteration's fit box (band_boxes): stage 2b and the second
                                Gaussian call run there only */
  float *cOmK, *cSK;         /* K * 1_dom, K * (1_dom I) (fit kernel) when the phases sum to the
                                domain (fit_shrink 0): the last phase's smoothed fields by
                                linearity, two fields fewer to smooth per iteration */
  float *bM[MAXP], *bMI[MAXP]; /* the persistent box sums (incr) */
  float *g;                  /* NULL for the constant step */
  double tau0, nu, mu, eps, band, w;
  double lambda[MAXP];
  double gm[MAXP];           /* global means (far value for an empty phase) */
  int ds[3], cn[3];
  size_t CN;
  float *cM[MAXP], *cMI[MAXP], *cA, *cOm, *cS;
  /* cB[p] = K * (1_dom f_p), cC[p] = K * (1_dom f_p^2) are written over cM[p] and cMI[p] once
   * the fit has read them (aliases, not owned) */
  float *cB[MAXP], *cC[MAXP];
  const float *fld[2 * MAXP + 1]; /* the NF fields interpolated in stage 4: A, B_0.., C_0.. */
  int NF;                    /* 2 P + 1 */
  uint8_t *flag;             /* bit 0: in the domain; bit 1: its 18 neighbours too */
  struct gauss_kernel k1[3], k2[3];
  int *ilo[3];
  float *iw[3];
  double shrink;             /* fit_shrink */
  float Hlut[LUT_N + 1], Dlut[LUT_N + 1];
  int nt;
  int fail;                  /* a stage could not allocate its scratch */
  long long flips[MAXT], active[MAXT];
  long long net[MAXT][2];    /* per thread and level set: voxels that became inside minus outside */
  uint32_t *flip[MAXT];      /* per thread: this step's sign changes, 2 v + j (v < 2^31) */
  size_t nflip[MAXT], capflip[MAXT];
  int aniso;                 /* some step h_a != 1 (lbf_grid_steps): derivatives scaled by ih */
  double ih[3], ih2[3], ihc[3]; /* 1 / h_a, 1 / h_a^2, 1 / (h_a h_b) for xy, xz, yz */
};

/* H and delta tabulated on [-eps, eps] (LUT_N intervals, linear interpolation: the error is
 * below 1e-6, and the same table everywhere keeps the result deterministic) */
static inline double lut(const float *t, double x, double eps)
{
  double u = (x + eps) * (LUT_N / (2.0 * eps));
  if (u <= 0) return t[0];
  if (u >= LUT_N) return t[LUT_N];
  int i = (int)u;
  double f = u - i;
  return t[i] + f * (t[i + 1] - t[i]);
}
static inline double heav(const struct eng *e, double x) { return lut(e->Hlut, x, e->eps); }
static inline double delt(const struct eng *e, double x) { return lut(e->Dlut, x, e->eps); }


/* The box sums of the x range [x0, x1) (whole cells) of coarse row (cy, cz) into bM, bMI:
 * zeroed, then every fine voxel added in (z, y, x) order, so a cell's sum is the same whether the
 * whole grid or only this range is recomputed. */
static void box_range(struct eng *e, int cy, int cz, int x0, int x1, int np)
{
  int n0 = e->n[0], n1 = e->n[1];
  double inv = 1.0 / ((double)e->ds[0] * e->ds[1] * e->ds[2]);
  size_t crow = ((size_t)cz * e->cn[1] + cy) * e->cn[0];
  int c0 = x0 / e->ds[0], c1 = (x1 + e->ds[0] - 1) / e->ds[0];
  for (int p = 0; p < np; p++) {
    memset(e->bM[p] + crow + c0, 0, sizeof(float) * (size_t)(c1 - c0));
    memset(e->bMI[p] + crow + c0, 0, sizeof(float) * (size_t)(c1 - c0));
  }
  for (int z = cz * e->ds[2]; z < (cz + 1) * e->ds[2] && z < e->n[2]; z++)
    for (int y = cy * e->ds[1]; y < (cy + 1) * e->ds[1] && y < n1; y++) {
      size_t row = ((size_t)z * n1 + y) * n0;
      for (int x = x0; x < x1; x++) {
        size_t v = row + x;
        if (e->dom && !e->dom[v]) continue;
        double hin[2], hout[2];
        for (int j = 0; j < e->nls; j++) {
          hin[j] = heav(e, e->phi[j][v] - e->shrink);
          hout[j] = 1.0 - (e->shrink > 0 ? heav(e, e->phi[j][v] + e->shrink) : hin[j]);
        }
        size_t c = crow + x / e->ds[0];
        double I = e->I[v];
        for (int p = 0; p < np; p++) {
          double m = 1;
          for (int j = 0; j < e->nls; j++) m *= (p >> j & 1) ? hout[j] : hin[j];
          e->bM[p][c] += (float)(m * inv);
          e->bMI[p][c] += (float)(m * I * inv);
        }
      }
    }
}

/* Stage 1: box sums of M_p and M_p I (p < P - 1, or all P with fit_shrink) into the coarse cells
 * of this slab, then the last phase (the domain minus the others). Incremental (e->incr): the
 * sums persist in bM, bMI and only the x chunks of coarse rows holding a fine voxel that changed
 * in the last step (e->rchg) are recomputed; the fit fields cM, cMI get a copy. */
static void stage_box(void *arg, int t, int nt)
{
  struct eng *e = arg;
  int clo, chi;
  if (nt == e->ntc) { clo = e->ccut[t]; chi = e->ccut[t + 1]; }
  else zrange(e->cn[2], t, nt, &clo, &chi);
  int np = e->shrink > 0 ? e->P : e->P - 1;
  int n0 = e->n[0], n1 = e->n[1];
  for (int cz = clo; cz < chi; cz++)
    for (int cy = 0; cy < e->cn[1]; cy++) {
      if (!e->incr || e->first) {
        box_range(e, cy, cz, 0, n0, np);
        continue;
      }
      uint64_t m = 0;
      for (int z = cz * e->ds[2]; z < (cz + 1) * e->ds[2] && z < e->n[2]; z++)
        for (int y = cy * e->ds[1]; y < (cy + 1) * e->ds[1] && y < n1; y++) {
          m |= e->rchg[(size_t)z * n1 + y];
          e->rchg[(size_t)z * n1 + y] = 0;
        }
      while (m) {
        int b = __builtin_ctzll(m), x1 = (b + 1) * e->cw;
        m &= m - 1;
        while (x1 / e->cw < 64 && (m & 1ULL << (x1 / e->cw))) { /* merge runs of chunks */
          m &= ~(1ULL << (x1 / e->cw));
          x1 += e->cw;
        }
        box_range(e, cy, cz, b * e->cw, x1 < n0 ? x1 : n0, np);
      }
    }
  size_t cplane = (size_t)e->cn[0] * e->cn[1], c0 = (size_t)clo * cplane, c1 = (size_t)chi * cplane;
  if (e->incr)
    for (int p = 0; p < np; p++) {
      memcpy(e->cM[p] + c0, e->bM[p] + c0, sizeof(float) * (c1 - c0));
      memcpy(e->cMI[p] + c0, e->bMI[p] + c0, sizeof(float) * (c1 - c0));
    }
  if (e->shrink <= 0)
    for (size_t c = c0; c < c1; c++) {
      double rm = e->cOm[c], rmi = e->cS[c];
      for (int q = 0; q < e->P - 1; q++) {
        rm -= e->cM[q][c];
        rmi -= e->cMI[q][c];
      }
      if (rm < 0) rm = 0;
      e->cM[e->P - 1][c] = (float)rm;
      e->cMI[e->P - 1][c] = (float)rmi;
    }
}

/* Stage 2a: per coarse plane, the phases' mass and intensity sums (double), for the global
 * means; summed over the planes in order afterwards, so the total is the same for any thread
 * count */
static void stage_gsum(void *arg, int t, int nt)
{
  struct eng *e = arg;
  int clo, chi;
  zrange(e->cn[2], t, nt, &clo, &chi);
  size_t cplane = (size_t)e->cn[0] * e->cn[1];
  for (int cz = clo; cz < chi; cz++) {
    double gs[MAXP] = {0}, gm[MAXP] = {0};
    for (size_t c = (size_t)cz * cplane; c < (size_t)(cz + 1) * cplane; c++)
      for (int q = 0; q < e->P; q++) {
        gs[q] += e->cMI[q][c];
        gm[q] += e->cM[q][c];
      }
    for (int q = 0; q < e->P; q++) {
      e->psum[(size_t)cz * 2 * MAXP + q] = gs[q];
      e->psum[(size_t)cz * 2 * MAXP + MAXP + q] = gm[q];
    }
  }
}

/* The coarse boxes of this iteration (the narrow band): B = every cell the step can interpolate
 * from (the two corners of each voxel of a chunk it may visit), B2 = B grown by the second
 * kernel's radius (the fits needed there), B3 = B2 grown by the first kernel's (the first
 * Gaussian's box). Gaussians on B3 and B2 only are exact on B2 and B (gauss_smooth_box), so the
 * step reads the same values as with whole-grid passes. */
static void band_boxes(struct eng *e, int b3lo[3], int b3hi[3])
{
  int n[3] = {e->n[0], e->n[1], e->n[2]};
  const uint64_t *rc = e->runc[e->rcur];
  int lo[3] = {n[0], n[1], n[2]}, hi[3] = {-1, -1, -1};
  uint64_t all = 0;
  for (int z = 0; z < n[2]; z++)
    for (int y = 0; y < n[1]; y++) {
      uint64_t m = rc[(size_t)z * n[1] + y];
      if (!m) continue;
      all |= m;
      if (y < lo[1]) lo[1] = y;
      if (y > hi[1]) hi[1] = y;
      if (z < lo[2]) lo[2] = z;
      if (z > hi[2]) hi[2] = z;
    }
  if (!all) {
    for (int a = 0; a < 3; a++) e->b2lo[a] = e->b2hi[a] = b3lo[a] = b3hi[a] = 0;
    return;
  }
  /* rows next to a band row and chunks next to a band chunk are visited too */
  lo[0] = (__builtin_ctzll(all) - 1) * e->cw;
  hi[0] = (64 - __builtin_clzll(all) + 1) * e->cw - 1;
  lo[1]--; hi[1]++; lo[2]--; hi[2]++;
  for (int a = 0; a < 3; a++) {
    if (lo[a] < 0) lo[a] = 0;
    if (hi[a] > n[a] - 1) hi[a] = n[a] - 1;
    int c0 = e->ilo[a][lo[a]], c1 = e->ilo[a][hi[a]] + 2; /* exclusive; + 1 for the upper corner */
    if (c1 > e->cn[a]) c1 = e->cn[a];
    int r2 = e->k2[a].radius, r1 = e->k1[a].radius;
    e->b2lo[a] = c0 - r2 < 0 ? 0 : c0 - r2;
    e->b2hi[a] = c1 + r2 > e->cn[a] ? e->cn[a] : c1 + r2;
    b3lo[a] = e->b2lo[a] - r1 < 0 ? 0 : e->b2lo[a] - r1;
    b3hi[a] = e->b2hi[a] + r1 > e->cn[a] ? e->cn[a] : e->b2hi[a] + r1;
  }
}

/* Stage 2b: the regularised local means f_p from the smoothed K * (M_p I), K * M_p, written as
 * 1_dom f_p and 1_dom f_p^2 over the same fields (cB, cC alias cM, cMI). */
static void stage_fit(void *arg, int t, int nt)
{
  struct eng *e = arg;
  int clo, chi, L = e->P - 1;
  zrange(e->b2hi[2] - e->b2lo[2], t, nt, &clo, &chi);
  size_t cplane = (size_t)e->cn[0] * e->cn[1];
  for (int cz = e->b2lo[2] + clo; cz < e->b2lo[2] + chi; cz++)
    for (int cy = e->b2lo[1]; cy < e->b2hi[1]; cy++) {
      size_t c0 = (size_t)cz * cplane + (size_t)cy * e->cn[0];
      for (size_t c = c0 + e->b2lo[0]; c < c0 + e->b2hi[0]; c++) {
        if (e->cOmK) {
          /* the last phase by linearity: K * M_L = K * 1_dom - sum K * M_q (q < L), and the
           * same for M I */
          double km = e->cOmK[c], kmi = e->cSK[c];
          for (int q = 0; q < L; q++) {
            km -= e->cM[q][c];
            kmi -= e->cMI[q][c];
          }
          e->cM[L][c] = (float)(km > 0 ? km : 0);
          e->cMI[L][c] = (float)kmi;
        }
        for (int q = 0; q < e->P; q++) {
          double f = (e->cMI[q][c] + e->w * e->gm[q]) / (e->cM[q][c] + e->w);
          if (e->cM[q][c] <= 0 && e->gm[q] >= 4.0 * 255.0) f = e->gm[q];
          e->cB[q][c] = (float)(e->cOm[c] * f);
          e->cC[q][c] = (float)(e->cOm[c] * f * f);
        }
      }
    }
}

/* The NF coarse fields (A, B_0.., C_0..; e->fld) trilinearly at fine voxels, by rows:
 * rb[cx * NF + f] = the fields interpolated in (y, z) at coarse column cx (bilinear, zero-weight
 * corners skipped), built once per fine row and only for the columns a voxel of that row needs
 * (stamp[cx] = the row's number once built); then a voxel needs only its two x corners. */
struct irow {
  size_t off[4];
  double wk[4];
  int nk;
  long long id;
};

static void interp_row_begin(const struct eng *e, int y, int z, struct irow *ir)
{
  int y0 = e->ilo[1][y], z0 = e->ilo[2][z];
  double wy = e->iw[1][y], wz = e->iw[2][z];
  int y1 = wy > 0 ? y0 + 1 : y0, z1 = wz > 0 ? z0 + 1 : z0;
  size_t c0 = (size_t)e->cn[0], c01 = c0 * e->cn[1];
  size_t base[4] = {z0 * c01 + y0 * c0, z0 * c01 + y1 * c0, z1 * c01 + y0 * c0, z1 * c01 + y1 * c0};
  double w[4] = {(1 - wy) * (1 - wz), wy * (1 - wz), (1 - wy) * wz, wy * wz};
  ir->nk = 0;
  for (int k = 0; k < 4; k++)
    if (w[k] != 0) {
      ir->off[ir->nk] = base[k];
      ir->wk[ir->nk++] = w[k];
    }
  ir->id = (long long)z * e->n[1] + y;
}

static inline void interp_col(const struct eng *e, const struct irow *ir, int cx, double *rb,
                              long long *stamp)
{
  if (stamp[cx] == ir->id) return;
  stamp[cx] = ir->id;
  int nf = e->NF;
  double *o = rb + (size_t)cx * nf;
  if (ir->nk == 4) { /* the common case unrolled; the same sums in the same order */
    const double w0 = ir->wk[0], w1 = ir->wk[1], w2 = ir->wk[2], w3 = ir->wk[3];
    const size_t o0 = ir->off[0] + cx, o1 = ir->off[1] + cx, o2 = ir->off[2] + cx,
                 o3 = ir->off[3] + cx;
    for (int f = 0; f < nf; f++) {
      const float *F = e->fld[f];
      o[f] = ((w0 * F[o0] + w1 * F[o1]) + w2 * F[o2]) + w3 * F[o3];
    }
    return;
  }
  for (int f = 0; f < nf; f++) {
    const float *F = e->fld[f];
    double s = 0;
    for (int k = 0; k < ir->nk; k++) s += ir->wk[k] * F[ir->off[k] + cx];
    o[f] = s;
  }
}

static inline void interp_row(const struct eng *e, const struct irow *ir, double *rb,
                              long long *stamp, int x, double *out)
{
  int x0 = e->ilo[0][x], nf = e->NF;
  double wx = e->iw[0][x];
  interp_col(e, ir, x0, rb, stamp);
  const double *a = rb + (size_t)x0 * nf;
  if (wx > 0) {
    interp_col(e, ir, x0 + 1, rb, stamp);
    const double *b = a + nf;
    for (int f = 0; f < nf; f++) out[f] = (1 - wx) * a[f] + wx * b[f];
  } else {
    for (int f = 0; f < nf; f++) out[f] = a[f];
  }
}

/* Curvature div(grad phi/|grad phi|) (clamped to +-3) and Laplacian at x of the old rows R
 * (R[dz + 1][dy + 1] = the row at (y + dy, z + dz)); ok[a][s] = 0 where the neighbour is off the
 * grid or outside the domain (its value is then the centre's: Neumann); full = every one of the
 * 18 neighbours is inside, so no checks are needed. dom, v, sy, sz locate the domain voxel. */
static inline void curv_lap(const struct eng *e, const float *const R[3][3], int x,
                            const int ok[3][2], int full, size_t v, long long sy, long long sz,
                            int aniso, double *kappa, double *lap)
{
  double c = R[1][1][x], d1[3], d2[3];
  double nb[3][2];
  nb[0][0] = ok[0][0] ? R[1][1][x - 1] : c;
  nb[0][1] = ok[0][1] ? R[1][1][x + 1] : c;
  nb[1][0] = ok[1][0] ? R[1][0][x] : c;
  nb[1][1] = ok[1][1] ? R[1][2][x] : c;
  nb[2][0] = ok[2][0] ? R[0][1][x] : c;
  nb[2][1] = ok[2][1] ? R[2][1][x] : c;
  for (int a = 0; a < 3; a++) {
    double m = nb[a][0], p = nb[a][1];
    d1[a] = 0.5 * (p - m);
    d2[a] = p - 2.0 * c + m;
  }
  double dxy, dxz, dyz;
  if (full) {
    /* float sums, as the check-free stencil always did */
    dxy = 0.25 * (R[1][2][x + 1] - R[1][0][x + 1] - R[1][2][x - 1] + R[1][0][x - 1]);
    dxz = 0.25 * (R[2][1][x + 1] - R[0][1][x + 1] - R[2][1][x - 1] + R[0][1][x - 1]);
    dyz = 0.25 * (R[2][2][x] - R[0][2][x] - R[2][0][x] + R[0][0][x]);
  } else {
    /* the diagonal (a = sa side of axis A, b = sb side of axis B) if both of its face
     * neighbours are valid and it is in the domain, else the centre */
    long long st[3] = {1, sy, sz};
#define DIAG(A, B, sa, sb)                                                                        \
  ((ok[A][sa] && ok[B][sb] &&                                                                     \
    (!e->dom || e->dom[v + (sa ? st[A] : -st[A]) + (sb ? st[B] : -st[B])]))                       \
       ? (double)R[1 + (A == 2 ? (sa ? 1 : -1) : 0) + (B == 2 ? (sb ? 1 : -1) : 0)]              \
                  [1 + (A == 1 ? (sa ? 1 : -1) : 0) + (B == 1 ? (sb ? 1 : -1) : 0)]              \
                  [x + (A == 0 ? (sa ? 1 : -1) : 0)]                                              \
       : c)
    dxy = 0.25 * (DIAG(0, 1, 1, 1) - DIAG(0, 1, 1, 0) - DIAG(0, 1, 0, 1) + DIAG(0, 1, 0, 0));
    dxz = 0.25 * (DIAG(0, 2, 1, 1) - DIAG(0, 2, 1, 0) - DIAG(0, 2, 0, 1) + DIAG(0, 2, 0, 0));
    dyz = 0.25 * (DIAG(1, 2, 1, 1) - DIAG(1, 2, 1, 0) - DIAG(1, 2, 0, 1) + DIAG(1, 2, 0, 0));
#undef DIAG
  }
  if (aniso) {
    /* central differences over steps h_a: the derivatives in phi's length units */
    for (int a = 0; a < 3; a++) {
      d1[a] *= e->ih[a];
      d2[a] *= e->ih2[a];
    }
    dxy *= e->ihc[0];
    dxz *= e->ihc[1];
    dyz *= e->ihc[2];
  }
  double gx = d1[0], gy = d1[1], gz = d1[2];
  double g2 = gx * gx + gy * gy + gz * gz;
  *lap = d2[0] + d2[1] + d2[2];
  double k = 0;
  if (g2 > 1e-8) {
    k = (d2[0] * (gy * gy + gz * gz) + d2[1] * (gx * gx + gz * gz) + d2[2] * (gx * gx + gy * gy) -
         2.0 * (gx * gy * dxy + gx * gz * dxz + gy * gz * dyz)) /
        (g2 * sqrt(g2));
    /* the grid resolves curvatures up to about 3 per (finest) voxel step in 3-D; beyond that
     * the closed form is dividing noise by a vanishing gradient */
    if (k > 3) k = 3;
    if (k < -3) k = -3;
  }
  *kappa = k;
}

static inline int unclamped(float f, float band) { return f > -band && f < band; }

/* Stage 4: the explicit step at band voxels of this slab, in place. Every derivative reads the
 * OLD values (a Jacobi step, as with a second buffer): before a plane is written its old copy is
 * saved (two plane buffers per level set, alternating), planes of the neighbouring slabs come
 * from snapshots taken before the stage, and unwritten planes are read where they are. Rows
 * whose voxels and 6-neighbour rows are all at the clamp (e->runc) are skipped: nothing there
 * can change (lbf.h). */
/* stage 4: whether plane z has a row off the clamp in it or in a neighbour plane (rc: the
 * current rows' chunk masks) */
static inline int plane_needed(const uint64_t *rc, int z, int n1, int n2)
{
  for (int dz = -1; dz <= 1; dz++) {
    if (z + dz < 0 || z + dz >= n2) continue;
    const uint64_t *r = rc + (size_t)(z + dz) * n1;
    for (int y = 0; y < n1; y++)
      if (r[y]) return 1;
  }
  return 0;
}

/* stage 4, thread t's slab [lo, hi): plane z of each level set saved into buf[j][cur] before it
 * is stepped in place, and P[j][0..2] the old planes z - 1, z, z + 1 (NULL outside the grid; the
 * snapshot at the slab's ends; z - 1's saved copy when it was stepped) */
static inline void old_planes(const struct eng *e, int t, int z, int lo, int hi, float *buf[2][2], int cur,
                              int prev_saved, const float *P[2][3])
{
  int nls = e->nls, n2 = e->n[2];
  size_t plane = (size_t)e->n[0] * e->n[1];
  for (int j = 0; j < nls; j++) {
    float *f = e->phi[j];
    memcpy(buf[j][cur], f + (size_t)z * plane, sizeof(float) * plane);
    P[j][1] = buf[j][cur];
    if (z == 0) P[j][0] = NULL;
    else if (z == lo) P[j][0] = e->snap + (((size_t)t * 2 + 0) * nls + j) * plane;
    else P[j][0] = prev_saved ? buf[j][!cur] : f + (size_t)(z - 1) * plane;
    if (z == n2 - 1) P[j][2] = NULL;
    else if (z == hi - 1) P[j][2] = e->snap + (((size_t)t * 2 + 1) * nls + j) * plane;
    else P[j][2] = f + (size_t)(z + 1) * plane;
  }
}

/* stage 4: the chunks of row `row` (of the chunks m it may have moved) where some level set is
 * now off the clamp; a chunk outside m was at the clamp and did not move */
static inline uint64_t row_unclamped(const struct eng *e, uint64_t m, size_t row, float band)
{
  int cw = e->cw, n0 = e->n[0];
  uint64_t u = 0;
  for (uint64_t mm = m; mm; mm &= mm - 1) {
    int b = __builtin_ctzll(mm), xc0 = b * cw, xc1 = xc0 + cw < n0 ? xc0 + cw : n0;
    for (int j = 0; j < e->nls && !(u >> b & 1); j++) {
      const float *f = e->phi[j] + row;
      for (int x = xc0; x < xc1; x++)
        if (unclamped(f[x], band)) { u |= 1ULL << b; break; }
    }
  }
  return u;
}

/* stage 4: records one sign change (2 v + j) in thread t's list for the convergence rule;
 * 0 when the list cannot grow */
static inline int flip_push(struct eng *e, int t, uint32_t code)
{
  if (e->nflip[t] == e->capflip[t]) {
    size_t cap = e->capflip[t] ? 2 * e->capflip[t] : 4096;
    uint32_t *q = realloc(e->flip[t], sizeof *q * cap);
    if (!q) return 0;
    e->flip[t] = q;
    e->capflip[t] = cap;
  }
  e->flip[t][e->nflip[t]++] = code;
  return 1;
}

/* aniso is a constant in each of the two callers below: the cubic grid's step is compiled
 * without the steps' scaling (the unit-spacing code, as fast as it was) */
static inline __attribute__((always_inline)) void step_slab(struct eng *e, int t, int aniso)
{
  int lo = e->zcut[t], hi = e->zcut[t + 1];
  int n0 = e->n[0], n1 = e->n[1], n2 = e->n[2], nls = e->nls;
  long long sy = n0, sz = (long long)n0 * n1;
  size_t plane = (size_t)sz;
  const float band = (float)e->band, hw = nextafterf((float)(e->eps + e->shrink), INFINITY);
  const uint64_t *rc_ = e->runc[e->rcur];
  uint64_t *rn = e->runc[!e->rcur];
  const int cw = e->cw;
  long long flips = 0, active = 0, net[2] = {0, 0};
  e->nflip[t] = 0;
  double *rb = malloc(sizeof(double) * (size_t)e->cn[0] * (size_t)e->NF);
  long long *stamp = malloc(sizeof(long long) * (size_t)e->cn[0]);
  if (!rb || !stamp) { free(rb); free(stamp); e->fail = 1; return; }
  for (int cx = 0; cx < e->cn[0]; cx++) stamp[cx] = -1;
  struct irow ir = {{0}, {0}, 0, -1};
  float *buf[2][2];
  for (int j = 0; j < nls; j++)
    for (int b = 0; b < 2; b++) buf[j][b] = e->pbuf + (((size_t)t * nls + j) * 2 + b) * plane;
  int cur = 0, prev_saved = 0; /* prev_saved: plane z - 1 was written, its old copy is buf[][!cur] */
  for (int z = lo; z < hi; z++) {
    if (!plane_needed(rc_, z, n1, n2)) {
      memset(rn + (size_t)z * n1, 0, sizeof *rn * (size_t)n1);
      prev_saved = 0;
      continue;
    }
    const float *P[2][3];
    old_planes(e, t, z, lo, hi, buf, cur, prev_saved, P);
    for (int y = 0; y < n1; y++) {
      size_t ri = (size_t)z * n1 + y;
      /* the chunks where this row or its 4 neighbour rows are off the clamp, grown by one
       * chunk (x +- 1 across a chunk edge): only their voxels can move */
      uint64_t m = rc_[ri] | (y > 0 ? rc_[ri - 1] : 0) | (y < n1 - 1 ? rc_[ri + 1] : 0) |
                   (z > 0 ? rc_[ri - n1] : 0) | (z < n2 - 1 ? rc_[ri + n1] : 0);
      if (!m) {
        rn[ri] = 0;
        continue;
      }
      m |= (m << 1) | (m >> 1);
      size_t row = ri * n0;
      int rb_ready = 0;
      uint64_t chg = 0;
      int yz_inner = y > 0 && y < n1 - 1 && z > 0 && z < n2 - 1;
      const float *R[2][3][3];
      for (int j = 0; j < nls; j++)
        for (int dz = 0; dz < 3; dz++)
          for (int dy = 0; dy < 3; dy++)
            R[j][dz][dy] = (P[j][dz] && y + dy - 1 >= 0 && y + dy - 1 < n1)
                               ? P[j][dz] + (size_t)(y + dy - 1) * n0 : NULL;
      for (uint64_t mm = m; mm; mm &= mm - 1) {
        int xc0 = __builtin_ctzll(mm) * cw, xc1 = xc0 + cw < n0 ? xc0 + cw : n0;
        for (int x = xc0; x < xc1; x++) {
          size_t v = row + x;
          uint8_t fl = e->flag[v];
          if (!fl) continue;
          /* quick exit: every level set clamped here and at the 6 neighbours */
          int any = 0;
          for (int j = 0; j < nls && !any; j++) {
            const float *const(*r)[3] = R[j];
            if (unclamped(r[1][1][x], band) || (x > 0 && unclamped(r[1][1][x - 1], band)) ||
                (x < n0 - 1 && unclamped(r[1][1][x + 1], band)) ||
                (r[1][0] && unclamped(r[1][0][x], band)) ||
                (r[1][2] && unclamped(r[1][2][x], band)) ||
                (r[0][1] && unclamped(r[0][1][x], band)) ||
                (r[2][1] && unclamped(r[2][1][x], band)))
              any = 1;
          }
          if (!any) continue;
          int full = (fl & 2) && yz_inner && x > 0 && x < n0 - 1;
          int ok[3][2] = {{1, 1}, {1, 1}, {1, 1}};
          if (!full) {
            ok[0][0] = x > 0; ok[0][1] = x < n0 - 1;
            ok[1][0] = y > 0; ok[1][1] = y < n1 - 1;
            ok[2][0] = z > 0; ok[2][1] = z < n2 - 1;
            long long off[3][2] = {{-1, 1}, {-sy, sy}, {-sz, sz}};
            if (e->dom)
              for (int a = 0; a < 3; a++)
                for (int s = 0; s < 2; s++)
                  if (ok[a][s] && !e->dom[v + off[a][s]]) ok[a][s] = 0;
          }
          double h[2] = {0, 0}, fv[2 * MAXP + 1], es[MAXP];
          int have_e = 0;
          for (int j = 0; j < nls; j++) h[j] = heav(e, (double)R[j][1][1][x]);
          for (int j = 0; j < nls; j++) {
            const float *const(*r)[3] = R[j];
            float c = r[1][1][x];
            int act = unclamped(c, band) || (ok[0][0] && unclamped(r[1][1][x - 1], band)) ||
                      (ok[0][1] && unclamped(r[1][1][x + 1], band)) ||
                      (ok[1][0] && unclamped(r[1][0][x], band)) ||
                      (ok[1][1] && unclamped(r[1][2][x], band)) ||
                      (ok[2][0] && unclamped(r[0][1][x], band)) ||
                      (ok[2][1] && unclamped(r[2][1][x], band));
            if (!act) continue;
            active++;
            double kappa, lap;
            curv_lap(e, r, x, ok, full, v, sy, sz, aniso, &kappa, &lap);
            double dl = delt(e, c);
            double force = 0;
            if (dl > 0) {
              if (!have_e) {
                double I = e->I[v];
                if (!rb_ready) { interp_row_begin(e, y, z, &ir); rb_ready = 1; }
                interp_row(e, &ir, rb, stamp, x, fv);
                for (int q = 0; q < e->P; q++)
                  es[q] = e->lambda[q] * (I * I * fv[0] - 2.0 * I * fv[1 + q] + fv[1 + e->P + q]);
                have_e = 1;
              }
              for (int q = 0; q < e->P; q++) {
                double d = (q >> j & 1) ? -1.0 : 1.0;
                for (int k = 0; k < nls; k++)
                  if (k != j) d *= (q >> k & 1) ? 1 - h[k] : h[k];
                force += es[q] * d;
              }
            }
            double rate = -dl * force + e->nu * dl * kappa + e->mu * (lap - kappa);
            double tau = e->g ? e->tau0 * e->g[v] : e->tau0;
            double nv = c + tau * rate;
            if (nv > band) nv = band;
            if (nv < -band) nv = -band;
            float nf = (float)nv;
            e->phi[j][v] = nf;
            /* H(phi -+ shrink) is exactly 0 or 1 beyond hw = eps + shrink: a change out there
             * leaves the box sums as they are */
            if (nf != c && (fabsf(c) < hw || fabsf(nf) < hw || (c > 0) != (nf > 0)))
              chg |= 1ULL << (x / e->cw);
            if ((c > 0) != (nv > 0)) {
              flips++;
              net[j] += nv > 0 ? 1 : -1;
              if (!flip_push(e, t, 2 * (uint32_t)v + (uint32_t)j)) e->fail = 1;
            }
          }
        }
      }
      if (e->rchg) e->rchg[ri] |= chg;
      rn[ri] = row_unclamped(e, m, row, band);
    }
    cur = !cur;
    prev_saved = 1;
  }
  free(rb);
  free(stamp);
  e->flips[t] = flips;
  e->active[t] = active;
  e->net[t][0] = net[0];
  e->net[t][1] = net[1];
}

static void stage_step(void *arg, int t, int nt)
{
  (void)nt; /* always e->nt, sliced by e->zcut */
  step_slab(arg, t, 0);
}

static void stage_step_h(void *arg, int t, int nt)
{
  (void)nt;
  step_slab(arg, t, 1);
}

/* cut[0..nt]: slabs of planes 0..n-1 with about equal sums of w (a brain's lower half holds a
 * quarter less of its voxels than the upper: equal plane counts leave one core waiting) */
static void balance(const size_t *w, int n, int nt, int *cut)
{
  double tot = 0, acc = 0;
  for (int i = 0; i < n; i++) tot += (double)w[i];
  cut[0] = 0;
  int t = 1;
  for (int i = 0; i < n && t < nt; i++) {
    acc += (double)w[i];
    while (t < nt && acc >= tot * t / nt) cut[t++] = i + 1;
  }
  while (t < nt) cut[t++] = n;
  cut[nt] = n;
}

/* ---- setup, split over threads by z slabs (pure per voxel / per cell: the thread count does
 * not change a value) ---- */

struct setup {
  struct eng *e;
  const float *src;          /* the input intensities (scale) or K * I (edge) */
  double lo, hi;
};

static void setup_scale(void *arg, int t, int nt)
{
  struct setup *S = arg;
  struct eng *e = S->e;
  int lo, hi;
  zrange(e->n[2], t, nt, &lo, &hi);
  float *I = (float *)e->I;
  size_t plane = (size_t)e->n[0] * e->n[1];
  for (size_t v = (size_t)lo * plane; v < (size_t)hi * plane; v++)
    I[v] = (float)(255.0 * (S->src[v] - S->lo) / (S->hi - S->lo));
}

/* flag bit 0: in the domain; bit 1: its 26 neighbours too (the check-free stencil) */
static void setup_flag(void *arg, int t, int nt)
{
  struct eng *e = ((struct setup *)arg)->e;
  const uint8_t *dom = e->dom;
  int n0 = e->n[0], n1 = e->n[1], n2 = e->n[2], zlo, zhi;
  zrange(n2, t, nt, &zlo, &zhi);
  long long sy = n0, sz = (long long)n0 * n1;
  for (int z = zlo; z < zhi; z++)
    for (int y = 0; y < n1; y++)
      for (int x = 0; x < n0; x++) {
        size_t v = ((size_t)z * n1 + y) * n0 + x;
        uint8_t f = 0;
        if (!dom || dom[v]) {
          f = 1;
          if (x > 0 && x < n0 - 1 && y > 0 && y < n1 - 1 && z > 0 && z < n2 - 1) {
            int all = 1;
            if (dom)
              for (int dz = -1; dz <= 1 && all; dz++)
                for (int dy = -1; dy <= 1 && all; dy++)
                  for (int dx = -1; dx <= 1; dx++)
                    if (!dom[v + dx + dy * sy + dz * sz]) { all = 0; break; }
            if (all) f |= 2;
          }
        }
        e->flag[v] = f;
      }
}

/* the domain's share (cOm) and intensity (cS) per fit cell, voxels in (z, y, x) order */
static void setup_om(void *arg, int t, int nt)
{
  struct eng *e = ((struct setup *)arg)->e;
  int clo, chi;
  zrange(e->cn[2], t, nt, &clo, &chi);
  double inv = 1.0 / ((double)e->ds[0] * e->ds[1] * e->ds[2]);
  for (int z = clo * e->ds[2]; z < chi * e->ds[2] && z < e->n[2]; z++)
    for (int y = 0; y < e->n[1]; y++)
      for (int x = 0; x < e->n[0]; x++) {
        size_t v = ((size_t)z * e->n[1] + y) * e->n[0] + x;
        if (e->dom && !e->dom[v]) continue;
        size_t c = ((size_t)(z / e->ds[2]) * e->cn[1] + y / e->ds[1]) * e->cn[0] + x / e->ds[0];
        e->cOm[c] += (float)inv;
        if (e->cS) e->cS[c] += (float)(e->I[v] * inv);
      }
}

/* g of eq. 24 from sm = K * I (central differences, one-sided copies at the grid edge) */
static void setup_edge(void *arg, int t, int nt)
{
  struct setup *S = arg;
  struct eng *e = S->e;
  const float *sm = S->src;
  int n0 = e->n[0], n1 = e->n[1], n2 = e->n[2], zlo, zhi;
  zrange(n2, t, nt, &zlo, &zhi);
  size_t pl = (size_t)n0 * n1;
  for (int z = zlo; z < zhi; z++)
    for (int y = 0; y < n1; y++)
      for (int x = 0; x < n0; x++) {
        size_t v = ((size_t)z * n1 + y) * n0 + x;
        double gx = 0.5 * (sm[x < n0 - 1 ? v + 1 : v] - sm[x > 0 ? v - 1 : v]);
        double gy = 0.5 * (sm[y < n1 - 1 ? v + n0 : v] - sm[y > 0 ? v - n0 : v]);
        double gz = 0.5 * (sm[z < n2 - 1 ? v + pl : v] - sm[z > 0 ? v - pl : v]);
        if (e->aniso) { /* the gradient per unit length, not per voxel */
          gx *= e->ih[0];
          gy *= e->ih[1];
          gz *= e->ih[2];
        }
        e->g[v] = (float)(1.0 / (0.5 + sqrt(gx * gx + gy * gy + gz * gz)) + 1.0);
      }
}

static int cmpf(const void *a, const void *b)
{
  float x = *(const float *)a, y = *(const float *)b;
  return (x > y) - (x < y);
}

/* The domain's 1st and 99th intensity percentiles (on a deterministic subsample). */
static void percentiles(const struct volume *img, const uint8_t *dom, double *lo, double *hi)
{
  size_t N = vol_nvox3(img->dim), cnt = 0;
  for (size_t v = 0; v < N; v++) cnt += !dom || dom[v];
  size_t step = cnt / 200000 + 1, m = 0;
  float *s = malloc(sizeof(float) * (cnt / step + 2));
  *lo = 0;
  *hi = 1;
  if (!s || !cnt) { free(s); return; }
  size_t k = 0;
  for (size_t v = 0; v < N; v++)
    if (!dom || dom[v]) {
      if (k++ % step == 0) s[m++] = img->data[v];
    }
  qsort(s, m, sizeof(float), cmpf);
  *lo = s[(size_t)(0.01 * (m - 1))];
  *hi = s[(size_t)(0.99 * (m - 1))];
  if (*hi <= *lo) *hi = *lo + 1;
  free(s);
}

/* The noise s.d. of img inside dom, robustly: r = I - (mean of the 4 in-plane neighbours) at the
 * domain voxels whose 4 neighbours are in the domain too, s = 1.4826 median|r| / sqrt(5/4) (for
 * white noise of s.d. s, r has s.d. s sqrt(1 + 1/4); 1.4826 median|r| is a Gaussian's s.d.). The
 * median ignores the few residuals at tissue fronts, and in-plane neighbours only keep thick
 * slices (their partial volume along z) out of it. On a deterministic subsample of at most
 * ~400 k residuals. Returns 0 when no voxel has its 4 neighbours in the domain. */
double lbf_noise_sd(const struct volume *img, const uint8_t *dom)
{
  int n0 = img->dim[0], n1 = img->dim[1], n2 = img->dim[2];
  size_t cnt = 0, N = vol_nvox3(img->dim);
  for (size_t v = 0; v < N; v++) cnt += !dom || dom[v];
  size_t step = cnt / 400000 + 1, m = 0, k = 0;
  float *r = malloc(sizeof(float) * (cnt / step + 2));
  if (!r) return 0;
  const float *I = img->data;
  for (int z = 0; z < n2; z++)
    for (int y = 1; y < n1 - 1; y++)
      for (int x = 1; x < n0 - 1; x++) {
        size_t v = ((size_t)z * n1 + y) * n0 + x;
        if (dom && (!dom[v] || !dom[v - 1] || !dom[v + 1] || !dom[v - n0] || !dom[v + n0])) continue;
        if (k++ % step) continue;
        double q = I[v] - 0.25 * ((double)I[v - 1] + I[v + 1] + I[v - n0] + I[v + n0]);
        r[m++] = (float)fabs(q);
      }
  double sd = 0;
  if (m) {
    qsort(r, m, sizeof(float), cmpf);
    sd = 1.4826 * r[m / 2] / sqrt(1.25);
  }
  free(r);
  return sd;
}

static void eng_free(struct eng *e)
{
  if (e->ownI) free((void *)e->I);
  free(e->psum); free(e->pbuf); free(e->snap); free(e->runc[0]); free(e->runc[1]); free(e->rchg);
  free(e->g);
  for (int p = 0; p < MAXP; p++) {
    free(e->cM[p]); free(e->cMI[p]);
    if (e->incr) { free(e->bM[p]); free(e->bMI[p]); }
  }
  free(e->cA); free(e->cOm); free(e->cS); free(e->cOmK); free(e->cSK);
  free(e->flag);
  for (int a = 0; a < 3; a++) { free(e->ilo[a]); free(e->iw[a]); }
  for (int t = 0; t < MAXT; t++) free(e->flip[t]);
}

/* The engine's scalars from the parameters: H and delta tables, phase weights, threads, the
 * time step within its stability bound (lbf.h). */
static void eng_params(struct eng *e, const struct volume *img, const uint8_t *dom, int nls, const double *lambda,
                       const struct lbf_params *p, const double h[3], struct lbf_stats *s)
{
  memcpy(e->n, img->dim, sizeof e->n);
  e->N = vol_nvox3(e->n);
  e->dom = dom;
  e->nls = nls;
  e->P = 1 << nls;
  e->eps = p->eps;
  e->band = p->band;
  e->nu = p->nu;
  e->mu = p->mu;
  e->w = p->fit_prior > 0 ? p->fit_prior : 1e-6;
  e->nt = p->nthreads > 0 ? p->nthreads : tpool_default_threads();
  if (e->nt > MAXT) e->nt = MAXT;
  if (e->nt > e->n[2]) e->nt = e->n[2];
  e->shrink = p->fit_shrink > 0 ? p->fit_shrink : 0;
  for (int i = 0; i <= LUT_N; i++) {
    double x = -p->eps + 2.0 * p->eps * i / LUT_N;
    e->Hlut[i] = (float)lbf_heaviside(x, p->eps);
    e->Dlut[i] = (float)lbf_delta(x, p->eps);
  }
  for (int q = 0; q < e->P; q++) e->lambda[q] = lambda[q];

  /* the steps (lbf.h, "Lengths"): on a cubic grid none of the derivatives is rescaled, so the
   * arithmetic is the unit-spacing one bit for bit */
  e->aniso = h[0] != 1.0 || h[1] != 1.0 || h[2] != 1.0;
  for (int a = 0; a < 3; a++) {
    e->ih[a] = 1.0 / h[a];
    e->ih2[a] = 1.0 / (h[a] * h[a]);
  }
  e->ihc[0] = e->ih[0] * e->ih[1];
  e->ihc[1] = e->ih[0] * e->ih[2];
  e->ihc[2] = e->ih[1] * e->ih[2];

  /* stability bound (lbf.h) */
  double bound = lbf_tau_bound_h(p, h);
  e->tau0 = p->tau0 > 0 ? p->tau0 : bound;
  if (e->tau0 > bound) { e->tau0 = bound; s->tau_lowered = 1; }
  s->tau0 = e->tau0;
}

/* The fit grid (ds-fold coarser where sigma allows), its two kernel halves, and the linear
 * interpolation from it back to the voxels; sig is sigma in voxels per axis. */
static int eng_grid(struct eng *e, const struct lbf_params *p, const double sig[3], char *err, size_t errlen)
{
  for (int a = 0; a < 3; a++) {
    e->ds[a] = (p->coarse_fit && sig[a] >= 2.0 && e->n[a] >= 8) ? 2 : 1;
    e->cn[a] = (e->n[a] + e->ds[a] - 1) / e->ds[a];
    double d2 = (double)e->ds[a] * e->ds[a];
    /* the box average adds (ds^2 - 1)/12 and linear interpolation ds^2/6 fine voxels^2 */
    double s1 = sqrt((sig[a] * sig[a] - (d2 - 1) / 12.0) / d2);
    double s2 = sqrt((sig[a] * sig[a] - (e->ds[a] > 1 ? d2 / 6.0 : 0.0)) / d2);
    if (gauss_kernel_make(s1, 3.0, &e->k1[a]) || gauss_kernel_make(s2, 3.0, &e->k2[a]))
      return tp_fail(err, errlen, TP_EINVAL, "lbf: sigma too large for the kernel");
    e->ilo[a] = malloc(sizeof(int) * (size_t)e->n[a]);
    e->iw[a] = malloc(sizeof(float) * (size_t)e->n[a]);
    if (!e->ilo[a] || !e->iw[a]) return TP_ENOMEM;
    for (int i = 0; i < e->n[a]; i++) {
      double pos = (i + 0.5) / e->ds[a] - 0.5;
      int l = (int)floor(pos);
      double w = pos - l;
      if (l < 0) { l = 0; w = 0; }
      if (l >= e->cn[a] - 1) { l = e->cn[a] - 1; w = 0; }
      e->ilo[a][i] = l;
      e->iw[a][i] = (float)w;
    }
  }
  return 0;
}

/* Edge indicator g of eq. 24 from K * I (before the fit fields: K * I is a transient full field). */
static int eng_edge(struct eng *e, const double sig[3])
{
  struct gauss_kernel kf[3];
  for (int a = 0; a < 3; a++)
    if (gauss_kernel_make(sig[a], 3.0, &kf[a])) return TP_EINVAL;
  float *sm = lbf__alloc(sizeof(float) * e->N, 0);
  e->g = lbf__alloc(sizeof(float) * e->N, 0);
  if (!sm || !e->g) { free(sm); return TP_ENOMEM; }
  memcpy(sm, e->I, sizeof(float) * e->N);
  float *f1[1] = {sm};
  if (gauss_smooth(f1, 1, e->n, kf, e->nt)) { free(sm); return TP_ENOMEM; }
  struct setup SE = {e, sm, 0, 0};
  tpool_run(e->nt, setup_edge, &SE);
  free(sm);
  return 0;
}

/* The fit fields on the coarse grid: per phase M and MI (later B and C), A = K * 1_dom, the
 * domain's share and intensity, the domain flags, and the threads' z slabs. */
static int eng_fields(struct eng *e)
{
  struct setup S = {e, NULL, 0, 0};
  e->CN = vol_nvox3(e->cn);
  for (int q = 0; q < e->P; q++) {
    e->cM[q] = lbf__alloc(sizeof(float) * e->CN, 0);
    e->cMI[q] = lbf__alloc(sizeof(float) * e->CN, 0);
    e->cB[q] = e->cM[q];
    e->cC[q] = e->cMI[q];
    if (!e->cM[q] || !e->cMI[q]) return TP_ENOMEM;
  }
  e->cA = lbf__alloc(sizeof(float) * e->CN, 1);
  e->cOm = lbf__alloc(sizeof(float) * e->CN, 1);
  if (e->shrink <= 0) e->cS = lbf__alloc(sizeof(float) * e->CN, 1); /* only for the last phase */
  e->NF = 2 * e->P + 1;
  e->fld[0] = e->cA;
  for (int q = 0; q < e->P; q++) {
    e->fld[1 + q] = e->cB[q];
    e->fld[1 + e->P + q] = e->cC[q];
  }
  e->flag = lbf__alloc(e->N, 0);
  if (!e->cA || !e->cOm || (e->shrink <= 0 && !e->cS) || !e->flag) return TP_ENOMEM;
  tpool_run(e->nt, setup_flag, &S);
  /* slabs of equal domain shares (plus a plane's scan) for stages 4 and 1 */
  size_t *w = calloc((size_t)e->n[2] + (size_t)e->cn[2], sizeof *w);
  if (!w) return TP_ENOMEM;
  size_t plane = (size_t)e->n[0] * e->n[1];
  for (int z = 0; z < e->n[2]; z++) {
    size_t c = plane / 64 + 1;
    for (size_t v = (size_t)z * plane; v < (size_t)(z + 1) * plane; v++) c += e->flag[v] & 1;
    w[z] = c;
    w[e->n[2] + z / e->ds[2]] += c;
  }
  balance(w, e->n[2], e->nt, e->zcut);
  e->ntc = e->nt < e->cn[2] ? e->nt : e->cn[2];
  balance(w + e->n[2], e->cn[2], e->ntc, e->ccut);
  free(w);

  int ntc0 = e->nt < e->cn[2] ? e->nt : e->cn[2];
  tpool_run(ntc0, setup_om, &S);
  memcpy(e->cA, e->cOm, sizeof(float) * e->CN);
  float *f1[1] = {e->cA};
  if (gauss_smooth(f1, 1, e->cn, e->k2, e->nt)) return TP_ENOMEM;
  if (e->cS) {
    e->cOmK = lbf__alloc(sizeof(float) * e->CN, 0);
    e->cSK = lbf__alloc(sizeof(float) * e->CN, 0);
    if (!e->cOmK || !e->cSK) return TP_ENOMEM;
    memcpy(e->cOmK, e->cOm, sizeof(float) * e->CN);
    memcpy(e->cSK, e->cS, sizeof(float) * e->CN);
    float *f2[2] = {e->cOmK, e->cSK};
    if (gauss_smooth(f2, 2, e->cn, e->k1, e->nt)) return TP_ENOMEM;
  }
  return 0;
}

/* The level sets and the band: stage 4's plane buffers, the rows' unclamped x chunks, and the
 * persistent box sums of the incremental (two-phase) case. */
static int eng_band(struct eng *e, float *const *phi)
{
  int nls = e->nls;
  size_t plane = (size_t)e->n[0] * e->n[1], rows = (size_t)e->n[1] * e->n[2];
  for (int j = 0; j < nls; j++) e->phi[j] = phi[j];
  e->pbuf = malloc(sizeof(float) * plane * 2 * (size_t)nls * (size_t)e->nt);
  e->snap = malloc(sizeof(float) * plane * 2 * (size_t)nls * (size_t)e->nt);
  e->psum = malloc(sizeof(double) * 2 * MAXP * (size_t)e->cn[2]);
  if (!e->psum) return TP_ENOMEM;
  e->runc[0] = malloc(sizeof(uint64_t) * rows);
  e->runc[1] = malloc(sizeof(uint64_t) * rows);
  if (!e->pbuf || !e->snap || !e->runc[0] || !e->runc[1]) return TP_ENOMEM;
  /* x chunks (of the band rows and the incremental box sums): at most 64 per row, whole
   * coarse cells */
  e->cw = (e->n[0] + 63) / 64;
  e->cw = (e->cw + e->ds[0] - 1) / e->ds[0] * e->ds[0];
  const float band = (float)e->band;
  for (size_t r = 0; r < rows; r++) {
    uint64_t u = 0;
    for (int j = 0; j < nls; j++)
      for (int x = 0; x < e->n[0]; x++)
        if (unclamped(phi[j][r * e->n[0] + x], band)) u |= 1ULL << (x / e->cw);
    e->runc[0][r] = u;
  }
  e->incr = nls == 1;
  e->first = 1;
  if (e->incr) {
    e->rchg = calloc(rows, sizeof *e->rchg);
    if (!e->rchg) return TP_ENOMEM;
    for (int q = 0; q < e->P - 1; q++) {
      e->bM[q] = lbf__alloc(sizeof(float) * e->CN, 0);
      e->bMI[q] = lbf__alloc(sizeof(float) * e->CN, 0);
      if (!e->bM[q] || !e->bMI[q]) return TP_ENOMEM;
    }
  } else {
    for (int q = 0; q < e->P; q++) {
      e->bM[q] = e->cM[q];
      e->bMI[q] = e->cMI[q];
    }
  }
  return 0;
}

/* One iteration: box sums (stage 1), global means and the fit (stage 2), the smoothed fields
 * (stage 3), the step of every level set in place (stage 4); its times added to s. */
static int eng_iterate(struct eng *e, struct lbf_stats *s)
{
  int ntc = e->nt < e->cn[2] ? e->nt : e->cn[2];
  double ta = clock_now();
  tpool_run(ntc, stage_box, e);
  e->first = 0;
  double tb = clock_now();
  /* the global means */
  double gsum[MAXP] = {0}, gmass[MAXP] = {0};
  tpool_run(ntc, stage_gsum, e);
  for (int cz = 0; cz < e->cn[2]; cz++)
    for (int q = 0; q < e->P; q++) {
      gsum[q] += e->psum[(size_t)cz * 2 * MAXP + q];
      gmass[q] += e->psum[(size_t)cz * 2 * MAXP + MAXP + q];
    }
  double cellvox = (double)e->ds[0] * e->ds[1] * e->ds[2];
  for (int q = 0; q < e->P; q++)
    e->gm[q] = gmass[q] * cellvox >= 0.5 ? gsum[q] / gmass[q] : 4.0 * 255.0;
  float *fit[2 * MAXP];
  int nfit = e->cOmK ? e->P - 1 : e->P; /* cOmK: the last phase follows by linearity (stage_fit) */
  for (int q = 0; q < nfit; q++) { fit[2 * q] = e->cM[q]; fit[2 * q + 1] = e->cMI[q]; }
  int b3lo[3], b3hi[3];
  band_boxes(e, b3lo, b3hi);
  if (gauss_smooth_box(fit, 2 * nfit, e->cn, b3lo, b3hi, e->k1, e->nt)) return TP_ENOMEM;
  int ntf = e->b2hi[2] - e->b2lo[2] < e->nt ? e->b2hi[2] - e->b2lo[2] : e->nt;
  if (ntf > 0) tpool_run(ntf, stage_fit, e);
  float *ef[2 * MAXP];
  for (int q = 0; q < e->P; q++) { ef[2 * q] = e->cB[q]; ef[2 * q + 1] = e->cC[q]; }
  if (gauss_smooth_box(ef, 2 * e->P, e->cn, e->b2lo, e->b2hi, e->k2, e->nt)) return TP_ENOMEM;
  double tc = clock_now();
  /* old planes next to each slab, for stage 4's in-place step */
  for (int t = 0; t < e->nt; t++) {
    int zlo, zhi;
    size_t plane = (size_t)e->n[0] * e->n[1];
    zlo = e->zcut[t];
    zhi = e->zcut[t + 1];
    for (int j = 0; j < e->nls; j++) {
      if (zlo > 0)
        memcpy(e->snap + (((size_t)t * 2 + 0) * e->nls + j) * plane, e->phi[j] + (size_t)(zlo - 1) * plane,
               sizeof(float) * plane);
      if (zhi < e->n[2])
        memcpy(e->snap + (((size_t)t * 2 + 1) * e->nls + j) * plane, e->phi[j] + (size_t)zhi * plane,
               sizeof(float) * plane);
    }
  }
  tpool_run(e->nt, e->aniso ? stage_step_h : stage_step, e);
  e->rcur = !e->rcur;
  if (e->fail) return TP_ENOMEM;
  double td = clock_now();
  s->t_box += tb - ta;
  s->t_fit += tc - tb;
  s->t_step += td - tc;
  return 0;
}

/* ---- the convergence rule (lbf.h): Dice of each tested phase between now and k iterations ago ----
 *
 * Per domain voxel, in the spare bits of e->flag: bits 2-3 the phase now (bit j set = phi_j <= 0,
 * the phase index of lbf.h), bits 4-5 its parity over the window (bit j set = phi_j changed sign
 * an odd number of times in the last k iterations), so the phase k iterations ago is now ^ parity.
 * Per phase p: V[p] voxels in p now, Vo[p] k iterations ago, D[p] voxels in p now or then but not
 * both (the symmetric difference); Dice = 1 - D / (V + Vo), where a phase judged over the whole
 * grid (LBF_CONV_GRID) adds its voxels outside the domain (fixed) to both volumes. Each sign change of a step is recorded
 * (2 v + j) in a ring of the last k steps' lists: it toggles the phase and the parity when it
 * happens and the parity again when it leaves the window. The counts follow from the voxels' final
 * states, so the order in which the changes are applied does not matter (and neither does the
 * thread count). */
struct convst {
  int k;
  unsigned test;
  uint32_t **ring;
  size_t *rn, *rcap;
  long long V[MAXP], Vo[MAXP], D[MAXP];
  long long Vc[MAXP];        /* voxels outside the domain in phase p (they never change), for the
                                phases judged over the whole grid */
};

static inline void conv_count(struct convst *c, uint8_t f, int sgn)
{
  int cur = f >> 2 & 3, par = f >> 4 & 3, old = cur ^ par;
  c->V[cur] += sgn;
  c->Vo[old] += sgn;
  if (par) {
    c->D[cur] += sgn;
    c->D[old] += sgn;
  }
}

/* one recorded change: code = 2 v + j; add = 1 when it happens (phase and parity toggle), 0 when
 * it leaves the window (parity only) */
static inline void conv_apply(struct convst *c, uint8_t *flag, uint32_t code, int add)
{
  size_t v = code >> 1;
  int j = code & 1;
  uint8_t f = flag[v];
  conv_count(c, f, -1);
  f ^= (uint8_t)((add ? 1u << (2 + j) : 0u) | 1u << (4 + j));
  flag[v] = f;
  conv_count(c, f, 1);
}

static int conv_init(struct convst *c, struct eng *e, int k, unsigned test)
{
  memset(c, 0, sizeof *c);
  c->k = k;
  c->test = test;
  c->ring = calloc((size_t)k, sizeof *c->ring);
  c->rn = calloc((size_t)k, sizeof *c->rn);
  c->rcap = calloc((size_t)k, sizeof *c->rcap);
  if (!c->ring || !c->rn || !c->rcap) return TP_ENOMEM;
  for (size_t v = 0; v < e->N; v++) {
    if (!(e->flag[v] & 1)) {
      int q = 0;
      for (int j = 0; j < e->nls; j++)
        if (!(e->phi[j][v] > 0)) q |= 1 << j;
      if (test >> (LBF_CONV_GRID_SHIFT + q) & 1) c->Vc[q]++;
      continue;
    }
    uint8_t f = e->flag[v] & 3;
    for (int j = 0; j < e->nls; j++)
      if (!(e->phi[j][v] > 0)) f |= (uint8_t)(1u << (2 + j));
    e->flag[v] = f;
    conv_count(c, f, 1);
  }
  return 0;
}

static void conv_free(struct convst *c)
{
  if (c->ring)
    for (int i = 0; i < c->k; i++) free(c->ring[i]);
  free(c->ring);
  free(c->rn);
  free(c->rcap);
}

/* After step `it`: the changes of step it - k leave the window, this step's enter it (the threads'
 * lists, moved into the ring's slot). Returns 0 or TP_ENOMEM. */
static int conv_step(struct convst *c, struct eng *e, int it)
{
  int slot = it % c->k;
  if (it >= c->k)
    for (size_t i = 0; i < c->rn[slot]; i++) conv_apply(c, e->flag, c->ring[slot][i], 0);
  size_t n = 0;
  for (int t = 0; t < e->nt; t++) n += e->nflip[t];
  if (n > c->rcap[slot]) {
    uint32_t *q = realloc(c->ring[slot], sizeof *q * n);
    if (!q) return TP_ENOMEM;
    c->ring[slot] = q;
    c->rcap[slot] = n;
  }
  n = 0;
  for (int t = 0; t < e->nt; t++)
    for (size_t i = 0; i < e->nflip[t]; i++) {
      uint32_t code = e->flip[t][i];
      c->ring[slot][n++] = code;
      conv_apply(c, e->flag, code, 1);
    }
  c->rn[slot] = n;
  return 0;
}

/* the lowest Dice of the tested phases between now and k iterations ago (1 for a phase empty
 * both then and now) */
static double conv_dice(const struct convst *c)
{
  double m = 1.0;
  for (int q = 0; q < MAXP; q++) {
    long long vv = c->V[q] + c->Vo[q] + 2 * c->Vc[q];
    if (!(c->test >> q & 1) || vv == 0) continue;
    double d = 1.0 - (double)c->D[q] / (double)vv;
    if (d < m) m = d;
  }
  return m;
}

int lbf__evolve(const struct volume *img, const uint8_t *dom, int nls, float *const *phi,
                const double *lambda, unsigned conv_phases, const struct lbf_params *p,
                struct lbf_stats *st, char *err, size_t errlen)
{
  struct eng e;
  struct lbf_stats s;
  struct convst cv;
  int rc = TP_ENOMEM;
  long long *hist = NULL;
  memset(&cv, 0, sizeof cv);
  memset(&e, 0, sizeof e);
  memset(&s, 0, sizeof s);
  double t0 = clock_now();
  if (nls < 1 || nls > 2 || p->eps <= 0 || p->band <= p->eps || p->sigma_mm <= 0 ||
      p->conv_window < 1 || p->max_iter < 0 || p->mu < 0 || p->nu < 0 || p->nu_noise < 0 ||
      p->conv_tol < 0 || vol_nvox3(img->dim) > (size_t)INT32_MAX) {
    return tp_fail(err, errlen, TP_EINVAL, "lbf: invalid parameters");
  }
  size_t domn = 0;
  for (size_t v = 0; v < vol_nvox3(img->dim); v++) domn += !dom || dom[v];
  if (!domn) {
    return tp_fail(err, errlen, TP_EEMPTY, "lbf: empty domain");
  }

  /* intensities to [0, 255] */
  double lo = p->lo, hi = p->hi;
  if (!(hi > lo)) percentiles(img, dom, &lo, &hi);
  /* the length weight in the noise's units (lbf.h): nu = nu_noise lambda 2 s^2, s on the [0, 255]
   * scale (the noise s.d. scales with the intensities) */
  struct lbf_params pn = *p;
  if (p->nu_noise > 0) {
    s.noise_sd = lbf_noise_sd(img, dom) * 255.0 / (hi - lo);
    double lm = 0;
    for (int q = 0; q < (1 << nls); q++) lm += lambda[q];
    lm /= (1 << nls);
    pn.nu = p->nu_noise * lm * 2.0 * s.noise_sd * s.noise_sd;
  }
  s.nu = pn.nu;
  p = &pn;
  double h[3];
  lbf_grid_steps(img, p, h);
  eng_params(&e, img, dom, nls, lambda, p, h, &s);
  float *I = p->img_scratch ? img->data : lbf__alloc(sizeof(float) * e.N, 0);
  if (!I) goto fail;
  e.I = I;
  e.ownI = !p->img_scratch;
  struct setup S = {&e, img->data, lo, hi};
  tpool_run(e.nt, setup_scale, &S);

  double sp[3], sig[3];
  vol_spacing(img->ijk_to_lps, sp);
  for (int a = 0; a < 3; a++) sig[a] = p->sigma_mm / (sp[a] > 0 ? sp[a] : 1.0);
  if ((rc = eng_grid(&e, p, sig, err, errlen)) || (p->variable_step && (rc = eng_edge(&e, sig))) ||
      (rc = eng_fields(&e)) || (rc = eng_band(&e, phi)))
    goto fail;
  rc = TP_ENOMEM;
  hist = calloc((size_t)p->conv_window * 3, sizeof *hist);
  if (!hist || conv_init(&cv, &e, p->conv_window, conv_phases)) goto fail;
  long long *hist_f = hist + 2 * p->conv_window;
  long long window = 0, window_v[2] = {0, 0};
  int it;
  s.window_dice = 1.0;
  for (it = 0; it < p->max_iter; it++) {
    if ((rc = eng_iterate(&e, &s))) goto fail;
    rc = TP_ENOMEM;
    if (conv_step(&cv, &e, it)) goto fail;
    long long fl = 0, ac = 0, nt2[2] = {0, 0};
    for (int t = 0; t < e.nt; t++) {
      fl += e.flips[t];
      ac += e.active[t];
      nt2[0] += e.net[t][0];
      nt2[1] += e.net[t][1];
    }
    s.band_voxels = ac;
    if (it < LBF_HIST) s.changes[it] = fl;
    int slot = it % p->conv_window;
    for (int j = 0; j < nls; j++) {
      window_v[j] += nt2[j] - hist[2 * slot + j];
      hist[2 * slot + j] = nt2[j];
    }
    window += fl - hist_f[slot];
    hist_f[slot] = fl;
    /* convergence (lbf.h): every tested phase's Dice between now and conv_window iterations ago
     * at least 1 - conv_tol */
    s.window_dice = conv_dice(&cv);
    if (it + 1 >= p->conv_window && s.window_dice >= 1.0 - p->conv_tol) {
      it++;
      s.converged = 1;
      break;
    }
    if (p->progress) p->progress(p->progress_ctx, (double)(it + 1) / p->max_iter);
  }
  s.iterations = it;
  s.last_changes = window;
  s.last_volume_change = llabs(window_v[0]) > llabs(window_v[1]) ? llabs(window_v[0]) : llabs(window_v[1]);
  rc = 0;
  s.seconds = clock_now() - t0;
  if (st) *st = s;
fail:
  if (rc == TP_ENOMEM) tp_fail(err, errlen, rc, "lbf: out of memory");
  free(hist);
  conv_free(&cv);
  eng_free(&e);
  return rc;
}

int lbf_segment(const struct volume *img, const struct mask *domain, const struct mask *init,
                const struct lbf_params *p, struct mask *out, struct lbf_stats *st, char *err,
                size_t errlen)
{
  memset(out, 0, sizeof *out);
  for (int a = 0; a < 3; a++)
    if ((domain && domain->dim[a] != img->dim[a]) || init->dim[a] != img->dim[a]) {
      return tp_fail(err, errlen, TP_EINVAL, "lbf: domain/init dims differ from the image");
    }
  if (img->dim[3] > 1) {
    return tp_fail(err, errlen, TP_EINVAL, "lbf: 3-D images only");
  }
  size_t N = vol_nvox3(img->dim);
  float *phi = lbf__alloc(sizeof(float) * N, 0);
  if (!phi) return TP_ENOMEM;
  double h[3];
  lbf_grid_steps(img, p, h);
  lbf__init_phi(init->data, img->dim, h, p->band, p->nthreads, phi);
  double lam[2] = {p->lambda1, p->lambda2};
  float *ph[1] = {phi};
  /* the rule tests the mask, phase 0, over the whole grid: outside the domain phi keeps its
   * start, and the callers keep the start there (a band-limited refinement is judged against
   * the object it refines, not against the band); the outside's Dice follows from the same
   * change over a larger volume */
  int rc = lbf__evolve(img, domain ? domain->data : NULL, 1, ph, lam,
                       LBF_CONV_PHASE(0) | LBF_CONV_GRID(0), p, st, err, errlen);
  if (rc) { free(phi); return rc; }
  rc = mask_alloc(out, img->dim);
  if (rc) { free(phi); return rc; }
  vol_mat_copy(out->ijk_to_lps, img->ijk_to_lps);
  for (size_t v = 0; v < N; v++)
    out->data[v] = (phi[v] > 0 && (!domain || domain->data[v])) ? 1 : 0;
  free(phi);
  return 0;
}
