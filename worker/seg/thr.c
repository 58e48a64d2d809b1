/* thr: Otsu (1979) and Kapur, Sahoo & Wong (1985) thresholds, one or two, exhaustive (O(L^2) for
 * two thresholds on L = 256 bins, with prefix sums); the fuzzy ones (fwe, cheng) from fwe.h on the
 * same histogram. */
#include "thr.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fwe.h"
#include "tp_err.h"

int thr_find(const struct volume *img, const struct mask *domain, enum thr_method m, int nclasses,
             double t[2], double abc[3])
{
  if (nclasses < 2 || nclasses > 3) return TP_EINVAL;
  if (m != THR_OTSU && m != THR_KAPUR && m != THR_FWE && m != THR_CHENG) return TP_EINVAL;
  if (abc) abc[0] = abc[1] = abc[2] = 0;
  size_t N = vol_nvox3(img->dim), cnt = 0;
  const uint8_t *dom = domain ? domain->data : NULL;
  double mn = DBL_MAX, mx = -DBL_MAX;
  for (size_t v = 0; v < N; v++)
    if (!dom || dom[v]) {
      double x = img->data[v];
      if (x < mn) mn = x;
      if (x > mx) mx = x;
      cnt++;
    }
  if (!cnt) return TP_EEMPTY;
  if (!(mx > mn)) mx = mn + 1;
  const int L = THR_BINS;
  double h[THR_BINS] = {0}, bw = (mx - mn) / L;
  for (size_t v = 0; v < N; v++)
    if (!dom || dom[v]) {
      int b = (int)((img->data[v] - mn) / bw);
      h[b < 0 ? 0 : b >= L ? L - 1 : b] += 1.0 / cnt;
    }
  if (m == THR_FWE || m == THR_CHENG) {
    /* a bin index x stands for its centre, mn + (x + 0.5) bw; a half-integer threshold is a bin edge */
    struct fwe_result r;
    int rc = fwe_find(h, L, m == THR_FWE ? FWE_WEIGHTED : FWE_CHENG, nclasses, &r);
    if (rc) return rc;
    t[0] = mn + (r.t1 + 0.5) * bw;
    t[1] = nclasses == 3 ? mn + (r.t2 + 0.5) * bw : DBL_MAX;
    if (abc) {
      abc[0] = mn + (r.a + 0.5) * bw;
      abc[1] = mn + (r.b + 0.5) * bw;
      abc[2] = mn + (r.c + 0.5) * bw;
    }
    return 0;
  }
  /* prefix sums: P = sum p, S = sum p i, E = sum p ln p */
  double P[THR_BINS + 1] = {0}, S[THR_BINS + 1] = {0}, E[THR_BINS + 1] = {0};
  for (int i = 0; i < L; i++) {
    P[i + 1] = P[i] + h[i];
    S[i + 1] = S[i] + h[i] * i;
    E[i + 1] = E[i] + (h[i] > 0 ? h[i] * log(h[i]) : 0);
  }
  /* score of class [a, b) */
  #define W(a, b) (P[b] - P[a])
  #define OTSU(a, b) (W(a, b) > 0 ? (S[b] - S[a]) * (S[b] - S[a]) / W(a, b) : 0.0)
  #define KAPUR(a, b) (W(a, b) > 0 ? log(W(a, b)) - (E[b] - E[a]) / W(a, b) : 0.0)
  double best = -DBL_MAX;
  int b1 = 1, b2 = 2;
  if (nclasses == 2) {
    for (int i = 1; i < L; i++) {
      double s = m == THR_OTSU ? OTSU(0, i) + OTSU(i, L) : KAPUR(0, i) + KAPUR(i, L);
      if (s > best) { best = s; b1 = i; }
    }
  } else {
    for (int i = 1; i < L - 1; i++)
      for (int j = i + 1; j < L; j++) {
        double s = m == THR_OTSU ? OTSU(0, i) + OTSU(i, j) + OTSU(j, L)
                                 : KAPUR(0, i) + KAPUR(i, j) + KAPUR(j, L);
        if (s > best) { best = s; b1 = i; b2 = j; }
      }
  }
  #undef W
  #undef OTSU
  #undef KAPUR
  /* bin b holds [mn + b bw, mn + (b+1) bw); the boundary between bin b-1 and b */
  t[0] = mn + b1 * bw;
  t[1] = nclasses == 3 ? mn + b2 * bw : DBL_MAX;
  return 0;
}

int thr_segment(const struct volume *img, const struct mask *domain, enum thr_method m, int nclasses,
                struct mask *out, double t[2], double abc[3])
{
  memset(out, 0, sizeof *out);
  int rc = thr_find(img, domain, m, nclasses, t, abc);
  if (rc) return rc;
  rc = mask_alloc(out, img->dim);
  if (rc) return rc;
  vol_mat_copy(out->ijk_to_lps, img->ijk_to_lps);
  size_t N = vol_nvox3(img->dim);
  for (size_t v = 0; v < N; v++)
    if (!domain || domain->data[v]) {
      double x = img->data[v];
      out->data[v] = (uint8_t)(x < t[0] ? 1 : (nclasses == 3 && x >= t[1]) ? 3 : 2);
    }
  return 0;
}
