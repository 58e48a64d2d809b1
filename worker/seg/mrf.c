/* mrf: the hidden Markov random field tissue classifier with a bias field (see mrf.h); the model
 * of FSL FAST (Zhang, Brady and Smith 2001, IEEE TMI 20(1), "HMRF-EM").
 *
 * DESIGN
 * Model: the observed intensity y_i = b_i x_i, with b a smooth multiplicative bias field and the
 * clean intensity x_i of a voxel of class l Gaussian N(mu_l, sigma_l^2), so that (up to a term
 * -log b_i common to all classes) the class log-likelihood is
 *   L_il = -log sigma_l - (y_i / b_i - mu_l)^2 / (2 sigma_l^2)
 * with, by default (pooled_var), one sigma for all classes: MR noise is the same in every tissue,
 * and a variance per class lets the class that takes the partial-volume voxels (GM) widen and take
 * the edges of the narrow ones (measured on the 3 % noise phantoms: docs/algorithms.md). The
 * labels carry the Potts prior P(x) ~ exp(-beta sum_<ij> w_ij [x_i != x_j]) over the
 * 6-neighbourhood inside the domain (the paper's pairwise clique potential), w_ij = 1 along the
 * finest axis and min spacing / spacing along the others.
 * EM (the paper's HMRF-EM), each iteration:
 *   1. classification: `sweeps` mean-field sweeps: the posterior of voxel i is
 *      q_il ~ exp(L_il + beta sum_j w_ij q_jl), the neighbours' labels replaced by their current
 *      posteriors (the expected cost beta sum_j w_ij (1 - q_jl), whose l-independent part
 *      cancels). The sweeps are red-black: the voxels of one parity of x + y + z read only the
 *      other's, so a sweep is Gauss-Seidel (no Jacobi oscillation) and every update is a fixed
 *      function of fixed inputs: the result does not depend on the thread count;
 *   2. means and variances from the posteriors and the corrected intensities y / b (pooled: the
 *      classes' variances averaged with their posterior masses as weights);
 *   3. the bias field, the weighted least-squares local factor (after Wells et al. 1996, whose
 *      estimate the paper adopts)
 *        b = G * (y sum_l q_l mu_l / sigma_l^2) / G * (sum_l q_l mu_l^2 / sigma_l^2),
 *      G a Gaussian low-pass of FWHM bias_fwhm_mm (20 mm: FAST's default, -l 20), then scaled
 *      to mean 1 over the domain (the class means take the scale). G runs on a grid of blocks of
 *      f voxels per axis (f = sigma/3 voxels when sigma >= 6 voxels, else 1; the block sums are a
 *      box filter of s.d. f/sqrt 12, under a tenth of sigma) and both smoothed sums are
 *      interpolated trilinearly back before their ratio is taken.
 * Starts from K-means (clus.h: histogram, deterministic) and b = 1; stops when at most tol of the
 * domain's voxels changed their most probable label in an iteration. Labels: the most probable
 * class, ranked by mean. Sums are per z slice (or per block row), added in order. */
#include "mrf.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "clus.h"
#include "gauss.h"
#include "tp_err.h"
#include "tpool.h"

void mrf_params_default(struct mrf_params *p)
{
  memset(p, 0, sizeof *p);
  p->k = 3;
  p->beta = 0.8;
  p->bias_fwhm_mm = 20.0;
  p->max_iter = 20;
  p->sweeps = 2;
  p->tol = 1e-3;
  p->pooled_var = 1;
  p->nthreads = 0;
}

struct st {
  const float *y;       /* intensities, the grid (borrowed) */
  const uint8_t *in;    /* domain */
  int dim[3], K;
  size_t N;
  float *q;             /* posteriors, K planes of N */
  float *b;             /* bias field, N (1 outside the domain) */
  uint8_t *lab;         /* most probable class (unranked), N */
  double mu[CLUS_MAXK], var[CLUS_MAXK], lsd[CLUS_MAXK]; /* lsd = log sigma */
  double wb[3];         /* beta * w_ij per axis */
  int colour;           /* the sweep's parity */
  int pooled;           /* one variance shared by the classes */
  double *s0, *s1, *s2; /* per slice [z * K + l]: sum q, q x, q x^2 (x = y / b) */
  size_t *chg;          /* per slice: voxels whose label changed */
  double *bsum, *bmin, *bmax; /* per slice: sum, min, max of b over the domain */
  size_t *bcnt;
  /* the bias field's block grid */
  int f[3], nb[3];
  float *cn, *cd;       /* per block: the numerator's and denominator's sums, smoothed in place */
  int *i0[3];           /* per axis and voxel: the lower block node of the interpolation */
  float *t[3];          /* and the weight of the upper one (node i0 + 1, clamped) */
};

static inline size_t vix(const int *d, int x, int y, int z) { return ((size_t)z * d[1] + y) * d[0] + x; }

/* 1. one half-sweep (the voxels of parity P->colour) over the slab of thread t */
static void sweep_slab(void *arg, int t, int nt)
{
  struct st *P = arg;
  int n0 = P->dim[0], n1 = P->dim[1], n2 = P->dim[2], K = P->K;
  size_t N = P->N;
  int zlo = (int)((long long)n2 * t / nt), zhi = (int)((long long)n2 * (t + 1) / nt);
  double e[CLUS_MAXK];
  for (int z = zlo; z < zhi; z++)
    for (int y = 0; y < n1; y++)
      for (int x = ((z + y + P->colour) & 1); x < n0; x += 2) {
        size_t i = vix(P->dim, x, y, z);
        if (!P->in[i]) continue;
        double xi = P->y[i] / P->b[i];
        for (int l = 0; l < K; l++) {
          double r = xi - P->mu[l];
          e[l] = -P->lsd[l] - r * r / (2 * P->var[l]);
        }
        /* the Potts prior through the neighbours' posteriors */
        size_t nbr[6];
        double w[6];
        int nn = 0;
        if (x > 0) nbr[nn] = i - 1, w[nn++] = P->wb[0];
        if (x + 1 < n0) nbr[nn] = i + 1, w[nn++] = P->wb[0];
        if (y > 0) nbr[nn] = i - n0, w[nn++] = P->wb[1];
        if (y + 1 < n1) nbr[nn] = i + n0, w[nn++] = P->wb[1];
        if (z > 0) nbr[nn] = i - (size_t)n0 * n1, w[nn++] = P->wb[2];
        if (z + 1 < n2) nbr[nn] = i + (size_t)n0 * n1, w[nn++] = P->wb[2];
        for (int a = 0; a < nn; a++) {
          size_t j = nbr[a];
          if (!P->in[j]) continue;
          for (int l = 0; l < K; l++) e[l] += w[a] * P->q[(size_t)l * N + j];
        }
        double m = e[0], s = 0;
        for (int l = 1; l < K; l++) m = fmax(m, e[l]);
        for (int l = 0; l < K; l++) s += (e[l] = exp(e[l] - m));
        for (int l = 0; l < K; l++) P->q[(size_t)l * N + i] = (float)(e[l] / s);
      }
}

/* 2. the per-slice sums of the M-step, and the labels' changes */
static void stats_slab(void *arg, int t, int nt)
{
  struct st *P = arg;
  int n0 = P->dim[0], n1 = P->dim[1], n2 = P->dim[2], K = P->K;
  size_t N = P->N;
  int zlo = (int)((long long)n2 * t / nt), zhi = (int)((long long)n2 * (t + 1) / nt);
  for (int z = zlo; z < zhi; z++) {
    double *s0 = P->s0 + (size_t)z * K, *s1 = P->s1 + (size_t)z * K, *s2 = P->s2 + (size_t)z * K;
    for (int l = 0; l < K; l++) s0[l] = s1[l] = s2[l] = 0;
    size_t chg = 0;
    for (size_t i = (size_t)z * n0 * n1; i < (size_t)(z + 1) * n0 * n1; i++) {
      if (!P->in[i]) continue;
      double xi = P->y[i] / P->b[i];
      int best = 0;
      for (int l = 0; l < K; l++) {
        double q = P->q[(size_t)l * N + i];
        s0[l] += q;
        s1[l] += q * xi;
        s2[l] += q * xi * xi;
        if (q > P->q[(size_t)best * N + i]) best = l;
      }
      chg += P->lab[i] != best;
      P->lab[i] = (uint8_t)best;
    }
    P->chg[z] = chg;
  }
}

/* 3a. the bias field's block sums over the block rows of z of thread t, straight into the
 * float fields the low-pass smooths: each block's two sums in double, over its voxels in z, y, x
 * order */
static void bias_bin(void *arg, int t, int nt)
{
  struct st *P = arg;
  int n0 = P->dim[0], n1 = P->dim[1], n2 = P->dim[2], K = P->K, *f = P->f, *nb = P->nb;
  size_t N = P->N;
  int blo = (int)((long long)nb[2] * t / nt), bhi = (int)((long long)nb[2] * (t + 1) / nt);
  double a[CLUS_MAXK], c[CLUS_MAXK];
  for (int l = 0; l < K; l++) a[l] = P->mu[l] / P->var[l], c[l] = P->mu[l] * P->mu[l] / P->var[l];
  for (int bz = blo; bz < bhi; bz++)
    for (int by = 0; by < nb[1]; by++)
      for (int bx = 0; bx < nb[0]; bx++) {
        double sn = 0, sd = 0;
        for (int z = bz * f[2]; z < (bz + 1) * f[2] && z < n2; z++)
          for (int y = by * f[1]; y < (by + 1) * f[1] && y < n1; y++)
            for (int x = bx * f[0]; x < (bx + 1) * f[0] && x < n0; x++) {
              size_t i = vix(P->dim, x, y, z);
              if (!P->in[i]) continue;
              double num = 0, den = 0;
              for (int l = 0; l < K; l++) {
                double q = P->q[(size_t)l * N + i];
                num += q * a[l];
                den += q * c[l];
              }
              sn += num * P->y[i];
              sd += den;
            }
        size_t b = vix(nb, bx, by, bz);
        P->cn[b] = (float)sn;
        P->cd[b] = (float)sd;
      }
}

/* 3b. the smoothed sums interpolated back, their ratio, and the per-slice sums for the mean */
static void bias_interp(void *arg, int t, int nt)
{
  struct st *P = arg;
  int n0 = P->dim[0], n1 = P->dim[1], n2 = P->dim[2], *nb = P->nb;
  int zlo = (int)((long long)n2 * t / nt), zhi = (int)((long long)n2 * (t + 1) / nt);
  for (int z = zlo; z < zhi; z++) {
    double sum = 0, mn = DBL_MAX, mx = -DBL_MAX;
    size_t cnt = 0;
    int z0 = P->i0[2][z], z1 = z0 + (z0 + 1 < nb[2]);
    float tz = P->t[2][z];
    for (int y = 0; y < n1; y++) {
      int y0 = P->i0[1][y], y1 = y0 + (y0 + 1 < nb[1]);
      float ty = P->t[1][y];
      for (int x = 0; x < n0; x++) {
        size_t i = vix(P->dim, x, y, z);
        if (!P->in[i]) continue;
        int x0 = P->i0[0][x], x1 = x0 + (x0 + 1 < nb[0]);
        double tx = P->t[0][x], v[2];
        const float *fl[2] = {P->cn, P->cd};
        for (int h = 0; h < 2; h++) {
          const float *F = fl[h];
          double c00 = F[vix(nb, x0, y0, z0)] * (1 - tx) + F[vix(nb, x1, y0, z0)] * tx;
          double c10 = F[vix(nb, x0, y1, z0)] * (1 - tx) + F[vix(nb, x1, y1, z0)] * tx;
          double c01 = F[vix(nb, x0, y0, z1)] * (1 - tx) + F[vix(nb, x1, y0, z1)] * tx;
          double c11 = F[vix(nb, x0, y1, z1)] * (1 - tx) + F[vix(nb, x1, y1, z1)] * tx;
          double c0 = c00 * (1 - ty) + c10 * ty, c1 = c01 * (1 - ty) + c11 * ty;
          v[h] = c0 * (1 - tz) + c1 * tz;
        }
        /* the denominator is positive at a domain voxel (its own block's weight is in it) */
        double bi = v[1] > 0 && v[0] > 0 ? v[0] / v[1] : 1.0;
        P->b[i] = (float)bi;
        sum += bi;
        mn = fmin(mn, bi);
        mx = fmax(mx, bi);
        cnt++;
      }
    }
    P->bsum[z] = sum;
    P->bmin[z] = mn;
    P->bmax[z] = mx;
    P->bcnt[z] = cnt;
  }
}

/* 3c. scales the field to mean 1 */
static void bias_scale(void *arg, int t, int nt)
{
  struct st *P = arg;
  size_t lo = P->N * (size_t)t / (size_t)nt, hi = P->N * (size_t)(t + 1) / (size_t)nt;
  float s = (float)P->bsum[0]; /* 1 / mean, set by the caller */
  for (size_t i = lo; i < hi; i++)
    if (P->in[i]) P->b[i] *= s;
}

/* the M-step from the per-slice sums; returns the fraction of the domain whose label changed */
static double m_step(struct st *P, size_t n, double var_floor)
{
  size_t chg = 0;
  for (int l = 0; l < P->K; l++) {
    double a = 0, b = 0, c = 0;
    for (int z = 0; z < P->dim[2]; z++) {
      a += P->s0[(size_t)z * P->K + l];
      b += P->s1[(size_t)z * P->K + l];
      c += P->s2[(size_t)z * P->K + l];
    }
    if (a > 0) {
      P->mu[l] = b / a;
      P->var[l] = fmax(c / a - P->mu[l] * P->mu[l], var_floor);
    }
  }
  if (P->pooled) {
    /* one variance for all classes: the pooled within-class variance */
    double a = 0, v = 0;
    for (int l = 0; l < P->K; l++) {
      double s0 = 0;
      for (int z = 0; z < P->dim[2]; z++) s0 += P->s0[(size_t)z * P->K + l];
      a += s0;
      v += s0 * P->var[l];
    }
    for (int l = 0; l < P->K; l++) P->var[l] = fmax(a > 0 ? v / a : P->var[l], var_floor);
  }
  for (int l = 0; l < P->K; l++) P->lsd[l] = 0.5 * log(P->var[l]);
  for (int z = 0; z < P->dim[2]; z++) chg += P->chg[z];
  return (double)chg / (double)n;
}

/* the interpolation tables of one axis: block j's node at the centre of its voxels */
static void interp_axis(int n, int f, int nb, int *i0, float *t)
{
  for (int x = 0; x < n; x++) {
    int j = x / f;
    double cj = (j * f + fmin((double)(j + 1) * f, n) - 1) / 2.0;
    if (x < cj && j > 0) j--;
    double c0 = (j * f + fmin((double)(j + 1) * f, n) - 1) / 2.0;
    double c1 = j + 1 < nb ? ((j + 1) * f + fmin((double)(j + 2) * f, n) - 1) / 2.0 : c0;
    i0[x] = j;
    t[x] = c1 > c0 ? (float)fmin(fmax((x - c0) / (c1 - c0), 0.0), 1.0) : 0.0f;
  }
}

static int cmp_double(const void *a, const void *b)
{
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

int mrf_segment(const struct volume *img, const struct mask *domain, const struct mrf_params *p,
                struct mask *out, struct mrf_result *res, char *err, size_t errlen)
{
  struct st P;
  memset(&P, 0, sizeof P);
  memset(out, 0, sizeof *out);
  struct mask init = {0};
  uint8_t *in = NULL; /* all ones when no domain is given (dm below: else the domain, borrowed) */
  int rc;
  if (!img->data || p->k < 2 || p->k > CLUS_MAXK || !(p->beta >= 0 && isfinite(p->beta)) ||
      !(p->bias_fwhm_mm >= 0 && isfinite(p->bias_fwhm_mm)) || p->max_iter < 1 || p->sweeps < 1 ||
      !(p->tol >= 0))
    return tp_fail(err, errlen, TP_EINVAL, "mrf: invalid parameters");
  int K = p->k;
  size_t N = vol_nvox3(img->dim), n = 0;
  /* the start: K-means labels (histogram, quantile starts: deterministic) */
  struct clus_params cp;
  clus_params_default(&cp);
  cp.method = CLUS_KMEANS;
  cp.k = K;
  if ((rc = clus_segment(img, domain, &cp, &init, NULL, err, errlen))) return rc;
  int n2 = img->dim[2];
  /* memory: the posteriors (K floats a voxel) and the field (one) are the model's; the labels
   * take over K-means' buffer and the domain is the caller's, so at the peak (the EM loop) no
   * byte-per-voxel array is held twice, and the output is allocated after q and b are freed */
  P.lab = init.data;
  init.data = NULL;
  for (size_t i = 0; i < N; i++) P.lab[i] = P.lab[i] ? (uint8_t)(P.lab[i] - 1) : 0;
  if (!domain) {
    in = malloc(N);
    if (in) memset(in, 1, N);
  }
  P.q = malloc(sizeof(float) * N * K);
  P.b = malloc(sizeof(float) * N);
  P.s0 = malloc(sizeof(double) * n2 * K);
  P.s1 = malloc(sizeof(double) * n2 * K);
  P.s2 = malloc(sizeof(double) * n2 * K);
  P.chg = malloc(sizeof(size_t) * n2);
  P.bsum = malloc(sizeof(double) * n2);
  P.bmin = malloc(sizeof(double) * n2);
  P.bmax = malloc(sizeof(double) * n2);
  P.bcnt = malloc(sizeof(size_t) * n2);
  if ((!domain && !in) || !P.q || !P.b || !P.s0 || !P.s1 || !P.s2 || !P.chg || !P.bsum || !P.bmin || !P.bmax ||
      !P.bcnt) {
    rc = tp_fail(err, errlen, TP_ENOMEM, "mrf: out of memory");
    goto fail;
  }
  const uint8_t *dm = domain ? domain->data : in;
  double lo = DBL_MAX, hi = -DBL_MAX;
  for (size_t i = 0; i < N; i++) {
    P.b[i] = 1.0f;
    for (int l = 0; l < K; l++) P.q[(size_t)l * N + i] = 0.0f;
    if (!dm[i]) continue;
    n++;
    lo = fmin(lo, img->data[i]);
    hi = fmax(hi, img->data[i]);
    P.q[(size_t)P.lab[i] * N + i] = 1.0f;
  }
  if (!n) { rc = tp_fail(err, errlen, TP_EEMPTY, "mrf: empty domain"); goto fail; }
  P.y = img->data;
  P.in = dm;
  memcpy(P.dim, img->dim, sizeof P.dim);
  P.K = K;
  P.N = N;
  P.pooled = p->pooled_var;
  double sp[3];
  vol_spacing(img->ijk_to_lps, sp);
  double spmin = fmin(sp[0], fmin(sp[1], sp[2]));
  for (int a = 0; a < 3; a++) P.wb[a] = p->beta * (sp[a] > 0 ? spmin / sp[a] : 1.0);
  /* the variances' floor: a class of (nearly) one grey value would otherwise take every voxel's
   * likelihood to infinity at its mean */
  double range = hi > lo ? hi - lo : 1.0, var_floor = 1e-6 * range * range;
  int nt = p->nthreads > 0 ? p->nthreads : tpool_default_threads();
  if (nt > n2) nt = n2;
  if (nt < 1) nt = 1;
  /* the bias field's block grid and kernels */
  struct gauss_kernel gk[3];
  int use_bias = p->bias_fwhm_mm > 0;
  if (use_bias) {
    size_t nc = 1;
    for (int a = 0; a < 3; a++) {
      double sv = p->bias_fwhm_mm / (2 * sqrt(2 * log(2.0))) / (sp[a] > 0 ? sp[a] : 1.0);
      P.f[a] = sv >= 6 ? (int)(sv / 3) : 1;
      if (P.f[a] > img->dim[a]) P.f[a] = img->dim[a];
      P.nb[a] = (img->dim[a] + P.f[a] - 1) / P.f[a];
      nc *= (size_t)P.nb[a];
      /* one block along the axis: the field is constant along it, nothing to smooth */
      if (gauss_kernel_make(P.nb[a] > 1 ? sv / P.f[a] : 0.0, 3.0, &gk[a])) {
        rc = tp_fail(err, errlen, TP_EINVAL, "mrf: bias field FWHM %.1f mm too large", p->bias_fwhm_mm);
        goto fail;
      }
      P.i0[a] = malloc(sizeof(int) * img->dim[a]);
      P.t[a] = malloc(sizeof(float) * img->dim[a]);
      if (!P.i0[a] || !P.t[a]) { rc = tp_fail(err, errlen, TP_ENOMEM, "mrf: out of memory"); goto fail; }
      interp_axis(img->dim[a], P.f[a], P.nb[a], P.i0[a], P.t[a]);
    }
    P.cn = malloc(sizeof(float) * nc);
    P.cd = malloc(sizeof(float) * nc);
    if (!P.cn || !P.cd) { rc = tp_fail(err, errlen, TP_ENOMEM, "mrf: out of memory"); goto fail; }
  }
  /* the first means and variances: K-means' classes */
  tpool_run(nt, stats_slab, &P);
  m_step(&P, n, var_floor);
  int it, converged = 0;
  double changed = 1.0, bmin = 1.0, bmax = 1.0;
  for (it = 0; it < p->max_iter;) {
    for (int s = 0; s < p->sweeps; s++)
      for (P.colour = 0; P.colour < 2; P.colour++) tpool_run(nt, sweep_slab, &P);
    tpool_run(nt, stats_slab, &P);
    changed = m_step(&P, n, var_floor);
    it++;
    if (use_bias) {
      int ntb = nt < P.nb[2] ? nt : P.nb[2];
      tpool_run(ntb, bias_bin, &P);
      float *fields[2] = {P.cn, P.cd};
      if ((rc = gauss_smooth(fields, 2, P.nb, gk, nt))) {
        tp_fail(err, errlen, rc, "mrf: bias field smoothing failed");
        goto fail;
      }
      tpool_run(nt, bias_interp, &P);
      double sum = 0;
      size_t cnt = 0;
      bmin = DBL_MAX, bmax = -DBL_MAX;
      for (int z = 0; z < n2; z++) {
        sum += P.bsum[z];
        cnt += P.bcnt[z];
        if (P.bcnt[z]) bmin = fmin(bmin, P.bmin[z]), bmax = fmax(bmax, P.bmax[z]);
      }
      double mean = sum / (double)cnt;
      P.bsum[0] = 1.0 / mean;
      tpool_run(nt, bias_scale, &P);
      bmin /= mean;
      bmax /= mean;
      /* the corrected intensities y / b grow by the factor mean: so do the classes */
      for (int l = 0; l < K; l++) {
        P.mu[l] *= mean;
        P.var[l] *= mean * mean;
        P.lsd[l] = 0.5 * log(P.var[l]);
      }
    }
    if (changed <= p->tol) { converged = 1; break; }
  }
  /* labels: the most probable class, ranked by mean */
  double sorted[CLUS_MAXK];
  int rank[CLUS_MAXK];
  memcpy(sorted, P.mu, sizeof(double) * K);
  qsort(sorted, (size_t)K, sizeof(double), cmp_double);
  for (int l = 0; l < K; l++)
    for (int r = 0; r < K; r++)
      if (sorted[r] == P.mu[l]) { rank[l] = r; break; }
  free(P.q);
  free(P.b);
  P.q = P.b = NULL;
  if ((rc = mask_alloc(out, img->dim))) { tp_fail(err, errlen, rc, "mrf: out of memory"); goto fail; }
  vol_mat_copy(out->ijk_to_lps, img->ijk_to_lps);
  for (size_t i = 0; i < N; i++)
    if (dm[i]) out->data[i] = (uint8_t)(rank[P.lab[i]] + 1);
  if (res) {
    memset(res, 0, sizeof *res);
    res->k = K;
    for (int r = 0; r < K; r++) {
      res->centre[r] = sorted[r];
      for (int l = 0; l < K; l++)
        if (rank[l] == r) res->sd[r] = sqrt(P.var[l]);
    }
    res->bias_min = bmin;
    res->bias_max = bmax;
    res->bias_fwhm_mm = use_bias ? p->bias_fwhm_mm : 0;
    for (int a = 0; a < 3; a++) res->bias_grid[a] = use_bias ? P.nb[a] : 0;
    res->iterations = it;
    res->sweeps = it * p->sweeps;
    res->converged = converged;
    res->changed = changed;
  }
  rc = 0;
fail:
  if (rc) mask_free(out);
  mask_free(&init);
  free(in);
  free(P.q);
  free(P.b);
  free(P.lab);
  free(P.s0);
  free(P.s1);
  free(P.s2);
  free(P.chg);
  free(P.bsum);
  free(P.bmin);
  free(P.bmax);
  free(P.bcnt);
  for (int a = 0; a < 3; a++) free(P.i0[a]), free(P.t[a]);
  free(P.cn);
  free(P.cd);
  return rc;
}
