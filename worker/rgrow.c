/* rgrow: seeded region growing (see rgrow.h). */
#include "rgrow.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tp_err.h"

void rgrow_params_default(struct rgrow_params *p)
{
  memset(p, 0, sizeof *p);
  p->k = 2.5;
  p->min_tol = 10.0;
  p->seed_radius_mm = 5.0;
  p->passes = 3;
}

/* local mean of v's 3x3x3 neighbourhood inside the domain */
static float local_mean(const struct volume *img, const uint8_t *dom, int x, int y, int z)
{
  int n0 = img->dim[0], n1 = img->dim[1], n2 = img->dim[2];
  double s = 0;
  int c = 0;
  for (int dz = -1; dz <= 1; dz++) {
    int zz = z + dz;
    if (zz < 0 || zz >= n2) continue;
    for (int dy = -1; dy <= 1; dy++) {
      int yy = y + dy;
      if (yy < 0 || yy >= n1) continue;
      for (int dx = -1; dx <= 1; dx++) {
        int xx = x + dx;
        if (xx < 0 || xx >= n0) continue;
        size_t v = ((size_t)zz * n1 + yy) * n0 + xx;
        if (dom && !dom[v]) continue;
        s += img->data[v];
        c++;
      }
    }
  }
  return c ? (float)(s / c) : img->data[((size_t)z * n1 + y) * n0 + x];
}

int rgrow_segment(const struct volume *img, const struct mask *domain, const int seed[3],
                  const struct rgrow_params *p, struct mask *out, double *mean, double *sd,
                  char *err, size_t errlen)
{
  memset(out, 0, sizeof *out);
  int n0 = img->dim[0], n1 = img->dim[1], n2 = img->dim[2];
  const uint8_t *dom = domain ? domain->data : NULL;
  if (seed[0] < 0 || seed[1] < 0 || seed[2] < 0 || seed[0] >= n0 || seed[1] >= n1 || seed[2] >= n2) {
    if (err) snprintf(err, errlen, "rgrow: seed voxel (%d,%d,%d) outside the %dx%dx%d grid", seed[0],
                      seed[1], seed[2], n0, n1, n2);
    return TP_ESEED;
  }
  size_t N = vol_nvox3(img->dim);
  size_t sv = ((size_t)seed[2] * n1 + seed[1]) * n0 + seed[0];
  if (dom && !dom[sv]) {
    if (err) snprintf(err, errlen, "rgrow: seed outside the domain");
    return TP_ESEED;
  }
  float *lm = malloc(sizeof(float) * N);
  uint32_t *queue = malloc(sizeof(uint32_t) * N);
  int rc = mask_alloc(out, img->dim);
  if (!lm || !queue || rc || N > UINT32_MAX) {
    free(lm);
    free(queue);
    mask_free(out);
    return rc ? rc : TP_ENOMEM;
  }
  vol_mat_copy(out->ijk_to_lps, img->ijk_to_lps);
  for (int z = 0; z < n2; z++)
    for (int y = 0; y < n1; y++)
      for (int x = 0; x < n0; x++) lm[((size_t)z * n1 + y) * n0 + x] = local_mean(img, dom, x, y, z);
  /* first statistics: the ball around the seed */
  double sp[3];
  vol_spacing(img->ijk_to_lps, sp);
  double s1 = 0, s2 = 0, cnt = 0, r = p->seed_radius_mm;
  int rv[3];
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
  double mu = s1 / cnt, sig = sqrt(fmax(s2 / cnt - mu * mu, 0));
  int passes = p->passes > 0 ? p->passes : 1;
  for (int pass = 0; pass < passes; pass++) {
    double tol = fmax(p->k * sig, p->min_tol);
    memset(out->data, 0, N);
    size_t head = 0, tail = 0;
    queue[tail++] = (uint32_t)sv;
    out->data[sv] = 1;
    s1 = s2 = cnt = 0;
    while (head < tail) {
      size_t v = queue[head++];
      s1 += lm[v];
      s2 += (double)lm[v] * lm[v];
      cnt++;
      if (p->max_voxels && tail >= p->max_voxels) continue;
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
        if (fabs(lm[u] - mu) > tol) continue;
        out->data[u] = 1;
        queue[tail++] = (uint32_t)u;
      }
    }
    mu = s1 / cnt;
    sig = sqrt(fmax(s2 / cnt - mu * mu, 0));
  }
  if (mean) *mean = mu;
  if (sd) *sd = sig;
  free(lm);
  free(queue);
  return 0;
}
