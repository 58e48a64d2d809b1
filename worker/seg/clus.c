/* clus: K-means, FCM and KFCM on the domain's intensity histogram (see clus.h).
 * FCM (Bezdek): u_ic = 1 / sum_j (d_ic / d_jc)^(2/(m-1)), v_i = sum u^m x / sum u^m.
 * KFCM (Zhang & Chen 2003, Gaussian kernel): with K(x, v) = exp(-(x - v)^2 / s^2) the kernel
 * distance is 2 (1 - K), u_ic proportional to (1 - K(x_c, v_i))^(-1/(m-1)),
 * v_i = sum u^m K x / sum u^m K. */
#include "clus.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tp_err.h"

void clus_params_default(struct clus_params *p)
{
  memset(p, 0, sizeof *p);
  p->method = CLUS_KMEANS;
  p->k = 3;
  p->m = 2.0;
  p->max_iter = 300;
  p->tol = 1e-6;
}

static int cmpd(const void *a, const void *b)
{
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

int clus_segment(const struct volume *img, const struct mask *domain, const struct clus_params *p,
                 struct mask *out, struct clus_result *res, char *err, size_t errlen)
{
  memset(out, 0, sizeof *out);
  int k = p->k;
  if (k < 2 || k > CLUS_MAXK || (p->method != CLUS_KMEANS && !(p->m > 1.0))) {
    return tp_fail(err, errlen, TP_EINVAL, "clus: invalid parameters");
  }
  size_t N = vol_nvox3(img->dim);
  const uint8_t *dom = domain ? domain->data : NULL;
  double mn = DBL_MAX, mx = -DBL_MAX, s1 = 0, s2 = 0;
  size_t cnt = 0;
  for (size_t v = 0; v < N; v++)
    if (!dom || dom[v]) {
      double x = img->data[v];
      if (x < mn) mn = x;
      if (x > mx) mx = x;
      s1 += x;
      s2 += x * x;
      cnt++;
    }
  if (!cnt) {
    return tp_fail(err, errlen, TP_EEMPTY, "clus: empty domain");
  }
  double range = mx > mn ? mx - mn : 1.0;
  double *h = calloc(CLUS_BINS, sizeof *h);
  if (!h) return TP_ENOMEM;
  double bw = range / CLUS_BINS;
  for (size_t v = 0; v < N; v++)
    if (!dom || dom[v]) {
      int b = (int)((img->data[v] - mn) / bw);
      if (b >= CLUS_BINS) b = CLUS_BINS - 1;
      if (b < 0) b = 0;
      h[b] += 1;
    }
  double c[CLUS_MAXK];
  /* quantile start */
  {
    double acc = 0;
    int q = 0;
    for (int b = 0; b < CLUS_BINS && q < k; b++) {
      acc += h[b];
      while (q < k && acc >= (q + 0.5) / k * cnt) c[q++] = mn + (b + 0.5) * bw;
    }
    while (q < k) c[q++] = mx;
    for (int i = 1; i < k; i++)
      if (c[i] <= c[i - 1]) c[i] = c[i - 1] + 1e-3 * range;
  }
  double ks2 = p->kernel_sigma > 0 ? p->kernel_sigma : sqrt(fmax(s2 / cnt - (s1 / cnt) * (s1 / cnt), 1e-12));
  ks2 *= ks2;
  int it;
  for (it = 0; it < p->max_iter; it++) {
    double num[CLUS_MAXK] = {0}, den[CLUS_MAXK] = {0};
    for (int b = 0; b < CLUS_BINS; b++) {
      if (h[b] == 0) continue;
      double x = mn + (b + 0.5) * bw;
      if (p->method == CLUS_KMEANS) {
        int best = 0;
        for (int i = 1; i < k; i++)
          if (fabs(x - c[i]) < fabs(x - c[best])) best = i;
        num[best] += h[b] * x;
        den[best] += h[b];
        continue;
      }
      double d[CLUS_MAXK], u[CLUS_MAXK], kk[CLUS_MAXK], su = 0;
      int exact = -1;
      for (int i = 0; i < k; i++) {
        if (p->method == CLUS_FCM) {
          d[i] = (x - c[i]) * (x - c[i]);
        } else {
          kk[i] = exp(-(x - c[i]) * (x - c[i]) / ks2);
          d[i] = 1.0 - kk[i];
        }
        if (d[i] < 1e-300) exact = i;
      }
      for (int i = 0; i < k; i++) {
        if (exact >= 0) u[i] = i == exact;
        else u[i] = pow(d[i], -1.0 / (p->m - 1.0));
        su += u[i];
      }
      for (int i = 0; i < k; i++) {
        double um = pow(u[i] / su, p->m) * h[b];
        if (p->method == CLUS_KFCM) um *= kk[i];
        num[i] += um * x;
        den[i] += um;
      }
    }
    double move = 0;
    for (int i = 0; i < k; i++) {
      double nc = den[i] > 0 ? num[i] / den[i] : c[i];
      move = fmax(move, fabs(nc - c[i]));
      c[i] = nc;
    }
    if (move <= p->tol * range) { it++; break; }
  }
  qsort(c, (size_t)k, sizeof c[0], cmpd);
  int rc = mask_alloc(out, img->dim);
  if (rc) { free(h); return rc; }
  vol_mat_copy(out->ijk_to_lps, img->ijk_to_lps);
  /* per-bin label, so every voxel of a bin gets the same answer */
  uint8_t *lab = malloc(CLUS_BINS);
  if (!lab) { free(h); mask_free(out); return TP_ENOMEM; }
  for (int b = 0; b < CLUS_BINS; b++) {
    double x = mn + (b + 0.5) * bw, best = -1;
    int bi = 0;
    for (int i = 0; i < k; i++) {
      double score;
      if (p->method == CLUS_KMEANS || p->method == CLUS_FCM) score = -fabs(x - c[i]);
      else score = exp(-(x - c[i]) * (x - c[i]) / ks2); /* largest membership = largest kernel */
      if (i == 0 || score > best) { best = score; bi = i; }
    }
    lab[b] = (uint8_t)(bi + 1);
  }
  for (size_t v = 0; v < N; v++)
    if (!dom || dom[v]) {
      int b = (int)((img->data[v] - mn) / bw);
      if (b >= CLUS_BINS) b = CLUS_BINS - 1;
      if (b < 0) b = 0;
      out->data[v] = lab[b];
    }
  if (res) {
    res->k = k;
    memcpy(res->centre, c, sizeof c);
    res->iterations = it;
  }
  free(lab);
  free(h);
  return 0;
}
