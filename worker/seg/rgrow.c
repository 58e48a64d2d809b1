/* rgrow: seeded region growing (see rgrow.h). */
#include "rgrow.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tp_err.h"

#define RGROW_SEED_MIN 19
#define RGROW_SEED_WIDEN 4
#define RGROW_SEED_CLIP 3.0 /* robust first statistics: the values within this many robust s.d. (1.4826
                             * MAD) of the median */

void rgrow_params_default(struct rgrow_params *p)
{
  memset(p, 0, sizeof *p);
  p->k = 3.5;
  p->min_tol = 10.0;
  p->seed_radius_mm = 5.0;
  p->passes = 3;
  p->mean_radius_mm = 2.0;
  p->adapt_radius_mm = 0;
  p->max_passes = 12;
}

/* by running sums along each axis in turn (rgrow.h) */
int rgrow_box_mean(const float *in, const int n[3], const int r[3], float *out)
{
  size_t N = vol_nvox3(n), stride[3] = {1, (size_t)n[0], (size_t)n[0] * n[1]};
  int maxn = n[0] > n[1] ? (n[0] > n[2] ? n[0] : n[2]) : (n[1] > n[2] ? n[1] : n[2]);
  double *line = malloc(sizeof(double) * (size_t)(maxn + 1));
  if (!line) return TP_ENOMEM;
  if (out != in) memcpy(out, in, sizeof(float) * N);
  for (int a = 0; a < 3; a++) {
    int len = n[a];
    for (size_t base = 0; base < N; base++) {
      /* base runs over the line starts: voxels whose coordinate along a is 0 */
      if ((base / stride[a]) % (size_t)len != 0) continue;
      line[0] = 0;
      for (int i = 0; i < len; i++) line[i + 1] = line[i] + out[base + i * stride[a]];
      for (int i = 0; i < len; i++) {
        int lo = i - r[a] < 0 ? 0 : i - r[a], hi = i + r[a] + 1 > len ? len : i + r[a] + 1;
        out[base + i * stride[a]] = (float)((line[hi] - line[lo]) / (hi - lo));
      }
    }
  }
  free(line);
  return 0;
}

/* ref[v] for the voxels v of region m: the mean of lm over m's voxels within the box of
 * half-widths r (the ratio of two box means, the region's local trend); w1, w2: N floats */
static int local_ref(const float *lm, const uint8_t *m, const int n[3], const int r[3], float *ref,
                     float *w1, float *w2)
{
  size_t N = vol_nvox3(n);
  for (size_t v = 0; v < N; v++) {
    w1[v] = m[v] ? lm[v] : 0.0f;
    w2[v] = m[v] ? 1.0f : 0.0f;
  }
  if (rgrow_box_mean(w1, n, r, w1) || rgrow_box_mean(w2, n, r, w2)) return TP_ENOMEM;
  for (size_t v = 0; v < N; v++) ref[v] = m[v] && w2[v] > 0 ? w1[v] / w2[v] : 0.0f;
  return 0;
}

/* the sum of squared residuals lm - ref over the interior of region m (its nq voxels listed in
 * q): the voxels whose six neighbours on the grid all lie in m. The boundary layer is the
 * partial-volume rim (organ and neighbour in one voxel): its residuals about the organ's trend are
 * the contrast with the neighbour, not the organ's noise, and its share of the region grows with
 * the voxel (most of a spleen on a 5 mm grid), so a band taken from it widens with the voxel size
 * and lets the trend walk down the rim into the fat. Left as given (the whole region's sums) when
 * the interior holds fewer than RGROW_SEED_MIN voxels. */
static void interior_residuals(const float *lm, const float *ref, const uint8_t *m, const int n[3],
                               const uint32_t *q, size_t nq, double *r2, double *rn)
{
  double a2 = 0, c = 0;
  for (size_t i = 0; i < nq; i++) {
    size_t v = q[i], nb[6];
    int nn = vol_neighbours6(v, n, nb), k = 0;
    while (k < nn && m[nb[k]]) k++;
    if (k < nn) continue;
    double x = (double)lm[v] - ref[v];
    a2 += x * x;
    c++;
  }
  if (c >= RGROW_SEED_MIN) {
    *r2 = a2;
    *rn = c;
  }
}

/* the local-mean box: the voxels within mean_radius_mm along each axis, none beside the voxel
 * itself where the voxel is wider than twice that (a box forced to one voxel on a 5 mm grid is
 * 15 mm wide and smooths the organ's contacts away) (rgrow.h) */
void rgrow_box_radii(const struct volume *img, const struct rgrow_params *p, int br[3])
{
  double sp[3];
  vol_spacing(img->ijk_to_lps, sp);
  for (int a = 0; a < 3; a++) br[a] = (int)lround(p->mean_radius_mm / (sp[a] > 0 ? sp[a] : 1));
}

int rgrow_local_means(const struct volume *img, const struct rgrow_params *p, float *lm)
{
  int br[3];
  rgrow_box_radii(img, p, br);
  return rgrow_box_mean(img->data, img->dim, br, lm);
}

static int cmp_double(const void *a, const void *b)
{
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

/* the ball around c, widened on a coarse grid until it holds RGROW_SEED_MIN voxels (rgrow.h) */
int rgrow_seed_stats(const float *lm, const int n[3], const double sp[3], const uint8_t *dom, const int seed[3],
                     double seed_radius_mm, int robust, double *mean, double *sd)
{
  int n0 = n[0], n1 = n[1], n2 = n[2], rv[3];
  double s1, s2, cnt, r = seed_radius_mm, hmin = fmin(sp[0], fmin(sp[1], sp[2]));
  for (;;) {
    s1 = s2 = cnt = 0;
    for (int a = 0; a < 3; a++) rv[a] = (int)ceil(r / (sp[a] > 0 ? sp[a] : 1));
    for (int dz = -rv[2]; dz <= rv[2]; dz++)
      for (int dy = -rv[1]; dy <= rv[1]; dy++)
        for (int dx = -rv[0]; dx <= rv[0]; dx++) {
          int x = seed[0] + dx, y = seed[1] + dy, z = seed[2] + dz;
          if (x < 0 || y < 0 || z < 0 || x >= n0 || y >= n1 || z >= n2) continue;
          double d2 = dx * sp[0] * dx * sp[0] + dy * sp[1] * dy * sp[1] + dz * sp[2] * dz * sp[2];
          if (d2 > r * r) continue;
          size_t v = ((size_t)z * n1 + y) * n0 + x;
          if (dom && !dom[v]) continue;
          s1 += lm[v];
          s2 += (double)lm[v] * lm[v];
          cnt++;
        }
    if (cnt >= RGROW_SEED_MIN || r >= seed_radius_mm + RGROW_SEED_WIDEN * hmin) break;
    r += 0.5 * hmin;
  }
  *mean = cnt > 0 ? s1 / cnt : 0;
  *sd = cnt > 0 ? sqrt(fmax(s2 / cnt - *mean * *mean, 0)) : 0;
  if (!robust || cnt < 1) return 0;
  /* the same ball's values, sorted: median, then the median of the absolute deviations */
  double *b = malloc(sizeof(double) * (size_t)cnt);
  if (!b) return TP_ENOMEM;
  size_t k = 0;
  for (int dz = -rv[2]; dz <= rv[2]; dz++)
    for (int dy = -rv[1]; dy <= rv[1]; dy++)
      for (int dx = -rv[0]; dx <= rv[0]; dx++) {
        int x = seed[0] + dx, y = seed[1] + dy, z = seed[2] + dz;
        if (x < 0 || y < 0 || z < 0 || x >= n0 || y >= n1 || z >= n2) continue;
        if (dx * sp[0] * dx * sp[0] + dy * sp[1] * dy * sp[1] + dz * sp[2] * dz * sp[2] > r * r) continue;
        size_t v = ((size_t)z * n1 + y) * n0 + x;
        if (!dom || dom[v]) b[k++] = lm[v];
      }
  qsort(b, k, sizeof *b, cmp_double);
  double med = k % 2 ? b[k / 2] : 0.5 * (b[k / 2 - 1] + b[k / 2]);
  double *a = malloc(sizeof(double) * k);
  if (!a) {
    free(b);
    return TP_ENOMEM;
  }
  for (size_t i = 0; i < k; i++) a[i] = fabs(b[i] - med);
  qsort(a, k, sizeof *a, cmp_double);
  double lim = RGROW_SEED_CLIP * 1.4826 * (k % 2 ? a[k / 2] : 0.5 * (a[k / 2 - 1] + a[k / 2]));
  free(a);
  /* the mean and s.d. of the values within lim of the median: the majority tissue with its own
   * spread (a gradient across the ball included, which the MAD alone understates) */
  s1 = s2 = cnt = 0;
  for (size_t i = 0; i < k; i++)
    if (fabs(b[i] - med) <= lim) {
      s1 += b[i];
      s2 += b[i] * b[i];
      cnt++;
    }
  free(b);
  *mean = s1 / cnt;
  *sd = sqrt(fmax(s2 / cnt - *mean * *mean, 0));
  return 0;
}

int rgrow_segment(const struct volume *img, const struct mask *domain, const int seed[3],
                  const struct rgrow_params *p, struct mask *out, double *mean, double *sd,
                  double *growth, char *err, size_t errlen)
{
  memset(out, 0, sizeof *out);
  int n0 = img->dim[0], n1 = img->dim[1], n2 = img->dim[2];
  const uint8_t *dom = domain ? domain->data : NULL;
  if (seed[0] < 0 || seed[1] < 0 || seed[2] < 0 || seed[0] >= n0 || seed[1] >= n1 || seed[2] >= n2) {
    return tp_fail(err, errlen, TP_ESEED, "rgrow: seed voxel (%d,%d,%d) outside the %dx%dx%d grid", seed[0],
                      seed[1], seed[2], n0, n1, n2);
  }
  size_t N = vol_nvox3(img->dim);
  size_t sv = ((size_t)seed[2] * n1 + seed[1]) * n0 + seed[0];
  if (dom && !dom[sv]) {
    return tp_fail(err, errlen, TP_ESEED, "rgrow: seed outside the domain");
  }
  int adapt = p->adapt_radius_mm > 0;
  float *lm = malloc(sizeof(float) * N), *ref = NULL, *w1 = NULL, *w2 = NULL;
  uint8_t *prev = NULL;
  uint32_t *queue = malloc(sizeof(uint32_t) * N);
  int rc = mask_alloc(out, img->dim);
  if (adapt) {
    ref = malloc(sizeof(float) * N);
    w1 = malloc(sizeof(float) * N);
    w2 = malloc(sizeof(float) * N);
    prev = malloc(N);
  }
  if (!lm || !queue || rc || N > UINT32_MAX || (adapt && (!ref || !w1 || !w2 || !prev))) {
    rc = rc ? rc : TP_ENOMEM;
    goto fail;
  }
  vol_mat_copy(out->ijk_to_lps, img->ijk_to_lps);
  double sp[3];
  vol_spacing(img->ijk_to_lps, sp);
  int ar[3];
  for (int a = 0; a < 3; a++) {
    ar[a] = (int)lround(p->adapt_radius_mm / (sp[a] > 0 ? sp[a] : 1));
    if (ar[a] < 1) ar[a] = 1;
  }
  int br[3];
  rgrow_box_radii(img, p, br);
  if ((rc = rgrow_box_mean(img->data, img->dim, br, lm))) goto fail;
  /* first statistics: the ball around the seed */
  double mu, sig, s1, s2, cnt;
  if ((rc = rgrow_seed_stats(lm, img->dim, sp, dom, seed, p->seed_radius_mm, p->seed_robust, &mu, &sig))) goto fail;
  int passes = p->passes > 0 ? p->passes : 1;
  if (adapt && p->max_passes > passes) passes = p->max_passes;
  size_t last = 0;
  double added = 0;
  for (int pass = 0; pass < passes; pass++) {
    double tol = fmax(p->k * sig, p->min_tol);
    /* adaptive (pass >= 1): a voxel of the last pass's region is judged against the region's
     * local trend there (ref), a new one against the reference of the voxel it was reached
     * from, so that the acceptance band follows a slow drift of the organ's density (a
     * perfusion gradient: about 2 HU/mm inside the shared CT's liver) and still stops at an edge
     * (about 12 HU/mm at the organ's soft-tissue contacts) */
    int local = adapt && pass > 0;
    if (local) {
      /* the band's half-width from the residuals about the trend, not from the region's spread
       * (which grows with the drift it follows and would widen the band without end) */
      memcpy(prev, out->data, N);
      if ((rc = local_ref(lm, prev, img->dim, ar, ref, w1, w2))) goto fail;
      double r2 = 0, rn = 0;
      for (size_t v = 0; v < N; v++)
        if (prev[v]) {
          r2 += (lm[v] - ref[v]) * (double)(lm[v] - ref[v]);
          rn++;
        }
      /* where the local mean is the voxel itself, the rim's residuals are the whole contrast
       * with the neighbour (interior_residuals); a box averages them with the interior's */
      if (!br[0] && !br[1] && !br[2]) interior_residuals(lm, ref, prev, img->dim, queue, last, &r2, &rn);
      tol = fmax(p->k * sqrt(r2 / rn), p->min_tol);
    }
    memset(out->data, 0, N);
    size_t head = 0, tail = 0;
    queue[tail++] = (uint32_t)sv;
    out->data[sv] = 1;
    if (local && !prev[sv]) ref[sv] = (float)mu;
    s1 = s2 = cnt = 0;
    while (head < tail) {
      size_t v = queue[head++];
      s1 += lm[v];
      s2 += (double)lm[v] * lm[v];
      cnt++;
      if (p->max_voxels && tail >= p->max_voxels) continue;
      double c = local ? ref[v] : mu;
      int x = (int)(v % n0), y = (int)(v / n0 % n1), z = (int)(v / ((size_t)n0 * n1));
      long long nb[6];
      int nn = 0;
      if (x > 0) nb[nn++] = (long long)v - 1;
      if (x < n0 - 1) nb[nn++] = (long long)v + 1;
      if (y > 0) nb[nn++] = (long long)v - n0;
      if (y < n1 - 1) nb[nn++] = (long long)v + n0;
      if (z > 0) nb[nn++] = (long long)v - (long long)n0 * n1;
      if (z < n2 - 1) nb[nn++] = (long long)v + (long long)n0 * n1;
      for (int q = 0; q < nn; q++) {
        size_t u = (size_t)nb[q];
        if (out->data[u] || (dom && !dom[u])) continue;
        if (fabs(lm[u] - c) > tol) continue;
        out->data[u] = 1;
        if (local && !prev[u]) ref[u] = (float)c;
        queue[tail++] = (uint32_t)u;
      }
    }
    mu = s1 / cnt;
    sig = sqrt(fmax(s2 / cnt - mu * mu, 0));
    added = last && tail > last ? (double)(tail - last) / (double)last : 0;
    /* the passes beyond p->passes run while the region still changes */
    if (pass + 1 >= (p->passes > 0 ? p->passes : 1) && tail == last) break;
    last = tail;
  }
  if (mean) *mean = mu;
  if (sd) *sd = sig;
  if (growth) *growth = added;
  rc = 0;
fail:
  if (rc) mask_free(out);
  free(lm);
  free(queue);
  free(ref);
  free(w1);
  free(w2);
  free(prev);
  return rc;
}
