/* vol: allocation of volumes and masks, and the small affine-matrix helpers geometry needs. */
#include "vol.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "tp_err.h"

static int count(const int *dim, int n, size_t *out)
{
  size_t c = 1;
  for (int a = 0; a < n; a++) {
    if (dim[a] <= 0 || (size_t)dim[a] > SIZE_MAX / sizeof(float) / c) return TP_EINVAL;
    c *= (size_t)dim[a];
  }
  *out = c;
  return 0;
}

int vol_alloc(struct volume *v, const int dim[4])
{
  int d[4] = {dim[0], dim[1], dim[2], dim[3] < 1 ? 1 : dim[3]};
  size_t n;
  memset(v, 0, sizeof *v);
  if (count(d, 4, &n)) return TP_EINVAL;
  v->data = calloc(n, sizeof(float));
  if (!v->data) return TP_ENOMEM;
  memcpy(v->dim, d, sizeof d);
  vol_mat_identity(v->ijk_to_lps);
  return 0;
}

void vol_free(struct volume *v)
{
  if (!v) return;
  free(v->data);
  v->data = NULL;
}

int mask_alloc(struct mask *m, const int dim[3])
{
  size_t n;
  memset(m, 0, sizeof *m);
  if (count(dim, 3, &n)) return TP_EINVAL;
  m->data = calloc(n, 1);
  if (!m->data) return TP_ENOMEM;
  memcpy(m->dim, dim, 3 * sizeof(int));
  vol_mat_identity(m->ijk_to_lps);
  return 0;
}

void mask_free(struct mask *m)
{
  if (!m) return;
  free(m->data);
  m->data = NULL;
}

int mask_bbox(const uint8_t *m, const int dim[3], const int margin[3], int lo[3], int hi[3])
{
  int n0 = dim[0], n1 = dim[1], n2 = dim[2];
  lo[0] = n0; lo[1] = n1; lo[2] = n2;
  hi[0] = hi[1] = hi[2] = -1;
  for (int z = 0; z < n2; z++)
    for (int y = 0; y < n1; y++) {
      const uint8_t *r = m + ((size_t)z * n1 + y) * n0;
      for (int x = 0; x < n0; x++)
        if (r[x]) {
          if (x < lo[0]) lo[0] = x;
          if (x > hi[0]) hi[0] = x;
          if (y < lo[1]) lo[1] = y;
          if (y > hi[1]) hi[1] = y;
          if (z < lo[2]) lo[2] = z;
          if (z > hi[2]) hi[2] = z;
        }
    }
  if (hi[0] < 0) return TP_EEMPTY;
  for (int a = 0; a < 3; a++) {
    lo[a] = lo[a] - margin[a] < 0 ? 0 : lo[a] - margin[a];
    hi[a] = hi[a] + 1 + margin[a] > dim[a] ? dim[a] : hi[a] + 1 + margin[a];
  }
  return 0;
}

void vol_mat_copy(double dst[4][4], const double src[4][4]) { memcpy(dst, src, 16 * sizeof(double)); }

void vol_mat_identity(double m[4][4])
{
  memset(m, 0, 16 * sizeof(double));
  for (int i = 0; i < 4; i++) m[i][i] = 1.0;
}

void vol_mat_mul(double dst[4][4], const double a[4][4], const double b[4][4])
{
  for (int r = 0; r < 4; r++)
    for (int c = 0; c < 4; c++) {
      double s = 0;
      for (int k = 0; k < 4; k++) s += a[r][k] * b[k][c];
      dst[r][c] = s;
    }
}

int vol_mat_invert(double inv[4][4], const double m[4][4])
{
  /* Affine: invert the 3x3 part by cofactors, then the translation. */
  const double a = m[0][0], b = m[0][1], c = m[0][2], d = m[1][0], e = m[1][1], f = m[1][2],
               g = m[2][0], h = m[2][1], k = m[2][2];
  double det = a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g);
  if (!(fabs(det) > 1e-300) || !isfinite(det)) return TP_EGEOMETRY;
  double r[3][3] = {{(e * k - f * h) / det, (c * h - b * k) / det, (b * f - c * e) / det},
                    {(f * g - d * k) / det, (a * k - c * g) / det, (c * d - a * f) / det},
                    {(d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det}};
  vol_mat_identity(inv);
  for (int i = 0; i < 3; i++) {
    double t = 0;
    for (int j = 0; j < 3; j++) {
      inv[i][j] = r[i][j];
      t += r[i][j] * m[j][3];
    }
    inv[i][3] = -t;
  }
  return 0;
}

void vol_mat_apply(const double m[4][4], const double in[3], double out[3])
{
  double o[3];
  for (int r = 0; r < 3; r++) o[r] = m[r][0] * in[0] + m[r][1] * in[1] + m[r][2] * in[2] + m[r][3];
  memcpy(out, o, sizeof o);
}

void vol_spacing(const double m[4][4], double sp[3])
{
  for (int c = 0; c < 3; c++) sp[c] = sqrt(m[0][c] * m[0][c] + m[1][c] * m[1][c] + m[2][c] * m[2][c]);
}
