/* flicm: FLICM clustering (see flicm.h). Two membership buffers: an iteration reads the previous
 * memberships (for G) and writes the new ones, split over threads by z slabs; the centres are
 * then the per-slice sums added in slice order. */
#include "flicm.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "clus.h"
#include "nbhd.h"
#include "tp_err.h"
#include "tpool.h"

void flicm_params_default(struct flicm_params *p)
{
  p->k = 3;
  p->m = 2;
  p->max_iter = 60;
  p->tol = 1e-4;
  p->nthreads = 0;
}

struct pass {
  const float *x;           /* intensities, the grid */
  const uint8_t *in;        /* domain, the grid */
  int dim[3], k;
  double m, v[CLUS_MAXK];
  const float *u0;          /* previous memberships, k planes of N */
  float *u1;                /* new memberships */
  double *num, *den;        /* per slice: [z * k + c] */
  double w[27];             /* 1 / (d_ij + 1) per offset; 0 for the centre */
};

static void pass_slab(void *arg, int t, int nt)
{
  struct pass *P = arg;
  int n0 = P->dim[0], n1 = P->dim[1], n2 = P->dim[2], K = P->k;
  size_t N = vol_nvox3(P->dim);
  int zlo = (int)((long long)n2 * t / nt), zhi = (int)((long long)n2 * (t + 1) / nt);
  double e = 1.0 / (P->m - 1), g[CLUS_MAXK], d[CLUS_MAXK];
  for (int z = zlo; z < zhi; z++) {
    double *num = P->num + (size_t)z * K, *den = P->den + (size_t)z * K;
    for (int c = 0; c < K; c++) num[c] = den[c] = 0;
    for (int y = 0; y < n1; y++)
      for (int x = 0; x < n0; x++) {
        size_t i = ((size_t)z * n1 + y) * n0 + x;
        if (!P->in[i]) continue;
        for (int c = 0; c < K; c++) g[c] = 0;
        /* eq. 17: the fuzzy factor from the neighbours' previous memberships */
        size_t nb[27];
        int off[27], nn = nbhd_window27(P->dim, P->in, x, y, z, nb, off);
        for (int s = 0; s < nn; s++) {
          if (off[s] == 13) continue; /* j != i */
          size_t j = nb[s];
          double xj = P->x[j];
          for (int c = 0; c < K; c++) {
            double a = 1.0 - P->u0[(size_t)c * N + j], q = xj - P->v[c];
            double am = P->m == 2 ? a * a : pow(a, P->m);
            g[c] += P->w[off[s]] * am * q * q;
          }
        }
        int zero = -1;
        for (int c = 0; c < K; c++) {
          double q = P->x[i] - P->v[c];
          d[c] = q * q + g[c];
          if (d[c] <= 0 && zero < 0) zero = c;
        }
        /* eq. 19 */
        for (int c = 0; c < K; c++) {
          double u;
          if (zero >= 0) u = c == zero;
          else {
            double s = 0;
            for (int l = 0; l < K; l++) s += e == 1 ? d[c] / d[l] : pow(d[c] / d[l], e);
            u = 1.0 / s;
          }
          P->u1[(size_t)c * N + i] = (float)u;
          double um = P->m == 2 ? u * u : pow(u, P->m);
          num[c] += um * P->x[i];
          den[c] += um;
        }
      }
  }
}

static int cmp_centre(const void *a, const void *b)
{
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

int flicm_segment(const struct volume *img, const struct mask *domain, const struct flicm_params *p,
                  struct mask *out, struct flicm_result *res, char *err, size_t errlen)
{
  struct pass P;
  memset(&P, 0, sizeof P);
  memset(out, 0, sizeof *out);
  uint8_t *in = NULL;
  float *u0 = NULL, *u1 = NULL;
  double *num = NULL, *den = NULL;
  struct mask init = {0};
  int rc;
  if (!img->data || p->k < 2 || p->k > CLUS_MAXK || !(p->m > 1) || p->max_iter < 0)
    return tp_fail(err, errlen, TP_EINVAL, "flicm: invalid parameters");
  size_t N = vol_nvox3(img->dim), n = 0;
  int K = p->k;
  /* start: FCM's centres (histogram; deterministic) */
  struct clus_params cp;
  clus_params_default(&cp);
  cp.method = CLUS_FCM;
  cp.k = K;
  cp.m = p->m;
  struct clus_result cr;
  if ((rc = clus_segment(img, domain, &cp, &init, &cr, err, errlen))) return rc;
  mask_free(&init);
  in = malloc(N);
  u0 = malloc(sizeof(float) * N * K);
  u1 = malloc(sizeof(float) * N * K);
  num = malloc(sizeof(double) * img->dim[2] * K);
  den = malloc(sizeof(double) * img->dim[2] * K);
  if (!in || !u0 || !u1 || !num || !den) { rc = TP_ENOMEM; goto fail; }
  double lo = DBL_MAX, hi = -DBL_MAX;
  for (size_t i = 0; i < N; i++) {
    in[i] = !domain || domain->data[i];
    if (!in[i]) continue;
    n++;
    lo = fmin(lo, img->data[i]);
    hi = fmax(hi, img->data[i]);
  }
  if (!n) { rc = tp_fail(err, errlen, TP_EEMPTY, "flicm: empty domain"); goto fail; }
  P.x = img->data;
  P.in = in;
  memcpy(P.dim, img->dim, sizeof P.dim);
  P.k = K;
  P.m = p->m;
  for (int c = 0; c < K; c++) P.v[c] = cr.centre[c];
  P.num = num;
  P.den = den;
  for (int o = 0; o < 27; o++) {
    int dx = o % 3 - 1, dy = o / 3 % 3 - 1, dz = o / 9 - 1;
    P.w[o] = o == 13 ? 0 : 1.0 / (sqrt((double)(dx * dx + dy * dy + dz * dz)) + 1);
  }
  /* the first memberships: FCM's (G = 0 for u = 1 everywhere) */
  for (size_t i = 0; i < (size_t)K * N; i++) u0[i] = 1.0f;
  P.u0 = u0;
  P.u1 = u1;
  int nt = p->nthreads > 0 ? p->nthreads : tpool_default_threads();
  if (nt > img->dim[2]) nt = img->dim[2];
  if (nt < 1) nt = 1;
  int it = 0, converged = 0;
  double stop = p->tol * (hi - lo);
  for (it = 0; it < p->max_iter; it++) {
    tpool_run(nt, pass_slab, &P);
    double move = 0;
    for (int c = 0; c < K; c++) {
      double a = 0, b = 0;
      for (int z = 0; z < img->dim[2]; z++) a += num[(size_t)z * K + c], b += den[(size_t)z * K + c];
      double v = b > 0 ? a / b : P.v[c];
      move = fmax(move, fabs(v - P.v[c]));
      P.v[c] = v;
    }
    float *t = u0;
    P.u0 = u0 = u1;
    P.u1 = u1 = t;
    /* the first pass is FCM's own step (G = 0): its centres do not move, so it is no test */
    if (it > 0 && move <= stop) { it++; converged = 1; break; }
  }
  /* labels: the largest membership, clusters ranked by centre */
  double sorted[CLUS_MAXK];
  int rank[CLUS_MAXK];
  memcpy(sorted, P.v, sizeof(double) * K);
  qsort(sorted, (size_t)K, sizeof(double), cmp_centre);
  for (int c = 0; c < K; c++)
    for (int r = 0; r < K; r++)
      if (sorted[r] == P.v[c]) { rank[c] = r; break; }
  if ((rc = mask_alloc(out, img->dim))) goto fail;
  vol_mat_copy(out->ijk_to_lps, img->ijk_to_lps);
  for (size_t i = 0; i < N; i++) {
    if (!in[i]) continue;
    int best = 0;
    for (int c = 1; c < K; c++)
      if (u0[(size_t)c * N + i] > u0[(size_t)best * N + i]) best = c;
    out->data[i] = (uint8_t)(rank[best] + 1);
  }
  if (res) {
    res->k = K;
    for (int c = 0; c < K; c++) res->centre[c] = sorted[c];
    res->iterations = it;
    res->converged = converged;
  }
  rc = 0;
fail:
  free(in);
  free(u0);
  free(u1);
  free(num);
  free(den);
  return rc;
}
