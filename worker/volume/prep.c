/* prep: preprocessing stages of the source paper (equation numbers in prep.h). Pure functions of
 * their inputs: no I/O, no printing. Sums run in double so that results do not depend on the
 * order of float accumulation. */
#include "prep.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tp_err.h"

static size_t nstack(const struct volume *v) { return v->dim[3] < 1 ? 1 : (size_t)v->dim[3]; }

int prep_window(struct volume *v, double level, double width)
{
  if (!(width > 0) || !isfinite(level)) return TP_EINVAL;
  const double lo = level - width / 2, hi = level + width / 2;
  size_t n = vol_nvox3(v->dim) * nstack(v);
  for (size_t i = 0; i < n; i++) {
    double x = v->data[i];
    v->data[i] = x <= lo ? 0.0f : x > hi ? 255.0f : (float)(255.0 * (x - lo) / width);
  }
  return 0;
}

double prep_iso_spacing(const struct volume *v)
{
  double sp[3];
  vol_spacing(v->ijk_to_lps, sp);
  return sp[0] < sp[1] ? sp[0] : sp[1];
}

int prep_resample(const struct volume *v, double mm, struct volume *out)
{
  double sp[3];
  int nd[4];
  memset(out, 0, sizeof *out);
  if (!(mm > 0)) return TP_EINVAL;
  vol_spacing(v->ijk_to_lps, sp);
  double f[3]; /* old index step per new index step */
  for (int a = 0; a < 3; a++) {
    if (!(sp[a] > 0)) return TP_EGEOMETRY;
    f[a] = mm / sp[a];
    if (fabs(f[a] - 1.0) < 1e-9) f[a] = 1.0;
    double ext = (v->dim[a] - 1) / f[a];
    if (ext > 1e6) return TP_ERANGE;
    nd[a] = (int)floor(ext + 1e-9) + 1;
  }
  nd[3] = (int)nstack(v);
  int rc = vol_alloc(out, nd);
  if (rc) return rc;
  vol_mat_copy(out->ijk_to_lps, v->ijk_to_lps);
  for (int r = 0; r < 3; r++)
    for (int a = 0; a < 3; a++) out->ijk_to_lps[r][a] = v->ijk_to_lps[r][a] * f[a];
  /* per-axis sample tables: lower index and weight of the upper neighbour */
  int *i0[3];
  double *w[3];
  for (int a = 0; a < 3; a++) {
    i0[a] = malloc((size_t)nd[a] * sizeof(int));
    w[a] = malloc((size_t)nd[a] * sizeof(double));
    if (!i0[a] || !w[a]) {
      for (int b = 0; b <= a; b++) { free(i0[b]); free(w[b]); }
      vol_free(out);
      return TP_ENOMEM;
    }
    for (int k = 0; k < nd[a]; k++) {
      double x = k * f[a];
      int lo = (int)floor(x);
      if (lo >= v->dim[a] - 1) { lo = v->dim[a] - 1; x = lo; }
      i0[a][k] = lo;
      w[a][k] = x - lo;
    }
  }
  const size_t sx = 1, sy = (size_t)v->dim[0], sz = sy * (size_t)v->dim[1];
  for (size_t t = 0; t < nstack(v); t++) {
    const float *src = v->data + t * vol_nvox3(v->dim);
    float *dst = out->data + t * vol_nvox3(nd);
    size_t o = 0;
    for (int k = 0; k < nd[2]; k++) {
      size_t bz = (size_t)i0[2][k] * sz, dz = w[2][k] > 0 ? sz : 0;
      double wz = w[2][k];
      for (int j = 0; j < nd[1]; j++) {
        size_t by = (size_t)i0[1][j] * sy, dy = w[1][j] > 0 ? sy : 0;
        double wy = w[1][j];
        for (int i = 0; i < nd[0]; i++, o++) {
          size_t bx = (size_t)i0[0][i] * sx, dx = w[0][i] > 0 ? sx : 0;
          double wx = w[0][i];
          const float *p = src + bz + by + bx;
          /* eq. 15: weights (1-w) and w along each axis */
          double c00 = p[0] * (1 - wx) + p[dx] * wx, c10 = p[dy] * (1 - wx) + p[dy + dx] * wx;
          double c01 = p[dz] * (1 - wx) + p[dz + dx] * wx, c11 = p[dz + dy] * (1 - wx) + p[dz + dy + dx] * wx;
          double c0 = c00 * (1 - wy) + c10 * wy, c1 = c01 * (1 - wy) + c11 * wy;
          dst[o] = (float)(c0 * (1 - wz) + c1 * wz);
        }
      }
    }
  }
  for (int a = 0; a < 3; a++) { free(i0[a]); free(w[a]); }
  return 0;
}

int prep_zmedian(struct volume *v, int n)
{
  if (n < 1 || !(n & 1)) return TP_EINVAL;
  if (n == 1 || v->dim[2] < 2) return 0;
  const int nz = v->dim[2], h = n / 2;
  const size_t plane = (size_t)v->dim[0] * (size_t)v->dim[1];
  float *col = malloc((size_t)nz * sizeof(float)), *win = malloc((size_t)n * sizeof(float));
  if (!col || !win) { free(col); free(win); return TP_ENOMEM; }
  for (size_t t = 0; t < nstack(v); t++) {
    float *base = v->data + t * vol_nvox3(v->dim);
    for (size_t p = 0; p < plane; p++) {
      for (int k = 0; k < nz; k++) col[k] = base[p + (size_t)k * plane];
      for (int k = 0; k < nz; k++) {
        int lo = k - h < 0 ? 0 : k - h, hi = k + h >= nz ? nz - 1 : k + h, m = hi - lo + 1;
        for (int a = 0; a < m; a++) { /* insertion sort: the window is short (n <= 99) */
          float x = col[lo + a];
          int b = a;
          while (b > 0 && win[b - 1] > x) { win[b] = win[b - 1]; b--; }
          win[b] = x;
        }
        base[p + (size_t)k * plane] = (m & 1) ? win[m / 2] : (float)(0.5 * ((double)win[m / 2 - 1] + win[m / 2]));
      }
    }
  }
  free(col);
  free(win);
  return 0;
}

void prep_mean_weights(int size, double *w)
{
  static const double b3[3] = {1, 2, 1}, b5[5] = {1, 4, 6, 4, 1};
  const double *b = size == 5 ? b5 : b3;
  double s = 0;
  for (int y = 0; y < size; y++)
    for (int x = 0; x < size; x++) s += b[y] * b[x];
  for (int y = 0; y < size; y++)
    for (int x = 0; x < size; x++) w[y * size + x] = b[y] * b[x] / s;
}

int prep_mean(struct volume *v, int size)
{
  /* The binomial weights are an outer product u(a) u(b), and the neighbours inside the image form
   * a rectangle, so eq. 16 with its normalisation over inside neighbours factors exactly into a
   * normalised 1-D pass along i, then one along j (sum of u(a) u(b) over the rectangle is the
   * product of the two 1-D sums). */
  if (size != 3 && size != 5) return TP_EINVAL;
  static const double b3[3] = {1, 2, 1}, b5[5] = {1, 4, 6, 4, 1};
  const double *u = size == 5 ? b5 : b3;
  const int nx = v->dim[0], ny = v->dim[1], h = size / 2;
  const size_t plane = (size_t)nx * (size_t)ny;
  double *tmp = malloc(plane * sizeof(double));
  if (!tmp) return TP_ENOMEM;
  for (size_t s = 0; s < (size_t)v->dim[2] * nstack(v); s++) {
    float *img = v->data + s * plane;
    for (int j = 0; j < ny; j++) {
      const float *row = img + (size_t)j * nx;
      for (int i = 0; i < nx; i++) {
        double acc = 0, ws = 0;
        for (int a = -h; a <= h; a++) {
          int x = i + a;
          if (x < 0 || x >= nx) continue;
          acc += u[a + h] * row[x];
          ws += u[a + h];
        }
        tmp[(size_t)j * nx + i] = acc / ws;
      }
    }
    for (int j = 0; j < ny; j++)
      for (int i = 0; i < nx; i++) {
        double acc = 0, ws = 0;
        for (int b = -h; b <= h; b++) {
          int y = j + b;
          if (y < 0 || y >= ny) continue;
          acc += u[b + h] * tmp[(size_t)y * nx + i];
          ws += u[b + h];
        }
        img[(size_t)j * nx + i] = (float)(acc / ws); /* eq. 16 */
      }
  }
  free(tmp);
  return 0;
}

#define EQ_BINS 4096
int prep_equalize(struct volume *v)
{
  const size_t n = vol_nvox3(v->dim);
  size_t *hist = malloc(EQ_BINS * sizeof *hist);
  if (!hist) return TP_ENOMEM;
  for (size_t t = 0; t < nstack(v); t++) {
    float *d = v->data + t * n;
    double lo = INFINITY, hi = -INFINITY;
    for (size_t i = 0; i < n; i++) {
      if (d[i] < lo) lo = d[i];
      if (d[i] > hi) hi = d[i];
    }
    if (!(hi > lo)) {
      for (size_t i = 0; i < n; i++) d[i] = 0;
      continue;
    }
    const double scale = (EQ_BINS - 1) / (hi - lo);
    memset(hist, 0, EQ_BINS * sizeof *hist);
    for (size_t i = 0; i < n; i++) hist[(int)((d[i] - lo) * scale)]++;
    size_t c = 0, cmin = hist[0];
    for (int b = 0; b < EQ_BINS; b++) { c += hist[b]; hist[b] = c; }
    const double den = (double)(n - cmin);
    for (size_t i = 0; i < n; i++) {
      size_t cb = hist[(int)((d[i] - lo) * scale)];
      d[i] = den > 0 ? (float)(255.0 * (double)(cb - cmin) / den) : 0.0f;
    }
  }
  free(hist);
  return 0;
}

double prep_snr(const struct volume *v)
{
  const size_t n = vol_nvox3(v->dim);
  if (n == 0 || !v->data) return NAN;
  double s = 0;
  for (size_t i = 0; i < n; i++) s += v->data[i];
  const double mean = s / (double)n;
  double q = 0;
  for (size_t i = 0; i < n; i++) {
    double d = v->data[i] - mean;
    q += d * d;
  }
  const double var = q / (double)n;
  if (var == 0) return mean == 0 ? NAN : INFINITY;
  return 10.0 * log10(mean * mean / var);
}

void prep_opts_default(struct prep_opts *o) { memset(o, 0, sizeof *o); }

int prep_run(struct volume *v, const struct prep_opts *o, struct prep_log *log, char *err, size_t errlen)
{
  int rc = 0;
  memset(log, 0, sizeof *log);
  if (o->window && (rc = prep_window(v, o->level, o->width))) {
    return tp_fail(err, errlen, rc, "window: width must be positive");
  }
  if (o->spacing != 0) {
    struct volume r;
    double mm = o->spacing < 0 ? prep_iso_spacing(v) : o->spacing;
    log->spacing = mm;
    if ((rc = prep_resample(v, mm, &r))) {
      return tp_fail(err, errlen, rc, "resampling to %g mm: %s", mm, tp_strerror(rc));
    }
    vol_free(v);
    *v = r;
  }
  log->snr_before = o->snr ? prep_snr(v) : NAN;
  if (o->zmedian && (rc = prep_zmedian(v, o->zmedian))) {
    return tp_fail(err, errlen, rc, "z median: length must be odd and positive");
  }
  if (o->mean && (rc = prep_mean(v, o->mean))) {
    return tp_fail(err, errlen, rc, "mean: size must be 3 or 5");
  }
  log->snr_after = o->snr ? prep_snr(v) : NAN;
  if (o->equalize && (rc = prep_equalize(v))) {
    return tp_fail(err, errlen, rc, "equalize: %s", tp_strerror(rc));
  }
  return 0;
}
