/* gauss: separable Gaussian smoothing (see gauss.h). Hand-written: the kernel is this project's
 * hot loop (LBF evaluates it a dozen times per iteration).
 *
 * DESIGN. Three passes, one per axis, each parallel over slabs. The i pass copies a line into a
 * zero-padded buffer and folds the symmetric taps (w[t] * (x[-t] + x[+t])); the j and k passes
 * work on whole rows at a time so that the inner loop runs over i with unit stride and the
 * compiler vectorises it. Each pass writes through a per-thread scratch buffer, so the fields are
 * updated in place and every output is the same fixed-order sum whatever the thread count. */
#include "gauss.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "tp_err.h"
#include "tpool.h"

/* The row loops below are independent per x and written to vectorise; the build's -O2 uses
 * GCC's "very cheap" vectoriser cost model, which leaves loops of unknown trip count scalar.
 * Per-element arithmetic is unchanged by vectorising (-ffp-contract=off still holds). */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("tree-vectorize", "vect-cost-model=dynamic")
#endif

int gauss_kernel_make(double sigma, double truncate, struct gauss_kernel *out)
{
  memset(out, 0, sizeof *out);
  if (!isfinite(sigma) || !isfinite(truncate) || truncate <= 0) return TP_EINVAL;
  if (sigma <= 0) {
    out->w[0] = 1.0f;
    return 0;
  }
  int r = (int)ceil(truncate * sigma);
  if (r < 1) r = 1;
  if (r > GAUSS_MAX_RADIUS) return TP_EINVAL;
  double w[GAUSS_MAX_RADIUS + 1], s = 0;
  for (int t = 0; t <= r; t++) {
    w[t] = exp(-0.5 * (double)t * t / (sigma * sigma));
    s += t ? 2 * w[t] : w[t];
  }
  out->radius = r;
  for (int t = 0; t <= r; t++) out->w[t] = (float)(w[t] / s);
  return 0;
}

struct smooth_ctx {
  float *const *f;
  int nf;
  int n0, n1, n2;            /* the grid */
  int lo[3], hi[3];          /* the box smoothed (zero outside it) */
  const struct gauss_kernel *k;
  int axis;
  int fail;
};

static void range(int n, int t, int nt, int *lo, int *hi)
{
  *lo = (int)((long long)n * t / nt);
  *hi = (int)((long long)n * (t + 1) / nt);
}

static int row_zero(const float *row, int n)
{
  for (int x = 0; x < n; x++)
    if (row[x] != 0.0f) return 0;
  return 1;
}

static void pass_i(struct smooth_ctx *c, int t, int nt)
{
  const struct gauss_kernel *k = &c->k[0];
  int r = k->radius, n0 = c->n0, w0n = c->hi[0] - c->lo[0], lo, hi;
  float *buf = malloc(sizeof(float) * (size_t)(w0n + 2 * r));
  if (!buf) { c->fail = 1; return; }
  for (int q = 0; q < r; q++) buf[q] = buf[r + w0n + q] = 0.0f;
  range(c->hi[2] - c->lo[2], t, nt, &lo, &hi);
  for (int f = 0; f < c->nf; f++)
    for (int z = c->lo[2] + lo; z < c->lo[2] + hi; z++)
      for (int y = c->lo[1]; y < c->hi[1]; y++) {
        float *row = c->f[f] + ((size_t)z * c->n1 + y) * n0 + c->lo[0];
        if (row_zero(row, w0n)) continue; /* smooths to zero: nothing to do */
        memcpy(buf + r, row, sizeof(float) * (size_t)w0n);
        const float *b = buf + r;
        /* tap-major with unit-stride inner loops (they vectorise); each output is still
         * w0 x + (w1 (x-1 + x+1)) + (w2 ...) ... in that order */
        const float w0 = k->w[0];
        for (int x = 0; x < w0n; x++) row[x] = w0 * b[x];
        for (int q = 1; q <= r; q++) {
          const float w = k->w[q];
          const float *lo = b - q, *hi = b + q;
          for (int x = 0; x < w0n; x++) row[x] += w * (lo[x] + hi[x]);
        }
      }
  free(buf);
}

/* Rows along one of the slow axes: `count` rows of n0 floats spaced `stride` apart (the axis being
 * smoothed), starting at base; out written to tmp then copied back. */
static void rows_axis(float *base, size_t stride, int count, int n0, const struct gauss_kernel *k,
                      float *tmp, int *nzc)
{
  int r = k->radius;
  /* nzc[p] = rows 0..p-1 that are not all zero: an output row whose 2r+1 input rows are all
   * zero is zero (the common case outside a band-shaped domain) */
  nzc[0] = 0;
  for (int p = 0; p < count; p++) nzc[p + 1] = nzc[p] + !row_zero(base + (size_t)p * stride, n0);
  if (nzc[count] == 0) return; /* all zero: smooths to itself */
  for (int p = 0; p < count; p++) {
    float *o = tmp + (size_t)p * n0;
    const float *c0 = base + (size_t)p * stride;
    int a0 = p - r < 0 ? 0 : p - r, a1 = p + r + 1 > count ? count : p + r + 1;
    if (nzc[a1] == nzc[a0]) continue; /* zero; written back below only if the input row is not */
    for (int x = 0; x < n0; x++) o[x] = k->w[0] * c0[x];
    for (int q = 1; q <= r; q++) {
      const float w = k->w[q];
      const float *a = p - q >= 0 ? base + (size_t)(p - q) * stride : NULL;
      const float *b = p + q < count ? base + (size_t)(p + q) * stride : NULL;
      if (a && b)
        for (int x = 0; x < n0; x++) o[x] += w * (a[x] + b[x]);
      else if (a)
        for (int x = 0; x < n0; x++) o[x] += w * a[x];
      else if (b)
        for (int x = 0; x < n0; x++) o[x] += w * b[x];
    }
  }
  for (int p = 0; p < count; p++) {
    int a0 = p - r < 0 ? 0 : p - r, a1 = p + r + 1 > count ? count : p + r + 1;
    float *dst = base + (size_t)p * stride;
    if (nzc[a1] != nzc[a0]) memcpy(dst, tmp + (size_t)p * n0, sizeof(float) * (size_t)n0);
    else if (nzc[p + 1] != nzc[p]) memset(dst, 0, sizeof(float) * (size_t)n0);
  }
}

static void pass_jk(struct smooth_ctx *c, int t, int nt)
{
  int n0 = c->n0, n1 = c->n1, w0n = c->hi[0] - c->lo[0], lo, hi;
  int count = c->axis == 1 ? c->hi[1] - c->lo[1] : c->hi[2] - c->lo[2];
  float *tmp = malloc(sizeof(float) * (size_t)w0n * (size_t)count);
  int *nzc = malloc(sizeof(int) * (size_t)(count + 1));
  if (!tmp || !nzc) { free(tmp); free(nzc); c->fail = 1; return; }
  int o = c->axis == 1 ? 2 : 1; /* the axis split over threads */
  range(c->hi[o] - c->lo[o], t, nt, &lo, &hi);
  for (int f = 0; f < c->nf; f++)
    for (int s = c->lo[o] + lo; s < c->lo[o] + hi; s++) {
      if (c->axis == 1)
        rows_axis(c->f[f] + ((size_t)s * n1 + c->lo[1]) * n0 + c->lo[0], (size_t)n0, count, w0n,
                  &c->k[1], tmp, nzc);
      else
        rows_axis(c->f[f] + ((size_t)c->lo[2] * n1 + s) * n0 + c->lo[0], (size_t)n0 * n1, count,
                  w0n, &c->k[2], tmp, nzc);
    }
  free(tmp);
  free(nzc);
}

static void smooth_worker(void *arg, int t, int nt)
{
  struct smooth_ctx *c = arg;
  if (c->axis == 0) pass_i(c, t, nt);
  else pass_jk(c, t, nt);
}

int gauss_smooth_box(float *const *fields, int nf, const int dim[3], const int lo[3],
                     const int hi[3], const struct gauss_kernel k[3], int nthreads)
{
  if (nf <= 0) return 0;
  if (dim[0] <= 0 || dim[1] <= 0 || dim[2] <= 0) return TP_EINVAL;
  for (int a = 0; a < 3; a++) {
    if (k[a].radius < 0 || k[a].radius > GAUSS_MAX_RADIUS) return TP_EINVAL;
    if (lo[a] < 0 || hi[a] > dim[a] || lo[a] > hi[a]) return TP_EINVAL;
    if (lo[a] == hi[a]) return 0; /* an empty box */
  }
  if (nthreads <= 0) nthreads = tpool_default_threads();
  struct smooth_ctx c = {fields, nf, dim[0], dim[1], dim[2], {lo[0], lo[1], lo[2]},
                         {hi[0], hi[1], hi[2]}, k, 0, 0};
  for (int a = 0; a < 3; a++) {
    if (k[a].radius == 0) continue;
    int slabs = a == 2 ? hi[1] - lo[1] : hi[2] - lo[2];
    c.axis = a;
    tpool_run(nthreads < slabs ? nthreads : slabs, smooth_worker, &c);
    if (c.fail) return TP_ENOMEM;
  }
  return 0;
}

int gauss_smooth(float *const *fields, int nf, const int dim[3], const struct gauss_kernel k[3],
                 int nthreads)
{
  const int lo[3] = {0, 0, 0};
  return gauss_smooth_box(fields, nf, dim, lo, dim, k, nthreads);
}
