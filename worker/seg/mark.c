/* mark: the seeded methods' markers (see mark.h). */
#include "mark.h"

#include <math.h>
#include <string.h>

#include "gauss.h"
#include "tp_err.h"

int mark_seeds(const struct volume *img, const int seed[3], const struct mark_params *p, float *s, uint8_t *lab,
               struct mark_stats *st)
{
  const int n0 = img->dim[0], n1 = img->dim[1], n2 = img->dim[2];
  const size_t N = vol_nvox3(img->dim);
  int rc;
  memset(st, 0, sizeof *st);
  memset(lab, MARK_FREE, N);
  for (size_t v = 0; v < N; v++) {
    float x = img->data[v];
    if (p->lo < p->hi) x = x < p->lo ? (float)p->lo : x > p->hi ? (float)p->hi : x;
    s[v] = x;
  }
  double sp[3];
  vol_spacing(img->ijk_to_lps, sp);
  /* the organ marker, the ball, and its statistics on the unsmoothed values */
  int r[3];
  for (int a = 0; a < 3; a++) r[a] = (int)floor(p->seed_radius_mm / sp[a]);
  double sum = 0, sum2 = 0;
  long long nb = 0, nbg = 0;
  for (int dz = -r[2]; dz <= r[2]; dz++)
    for (int dy = -r[1]; dy <= r[1]; dy++)
      for (int dx = -r[0]; dx <= r[0]; dx++) {
        int x = seed[0] + dx, y = seed[1] + dy, z = seed[2] + dz;
        double d2 = dx * sp[0] * dx * sp[0] + dy * sp[1] * dy * sp[1] + dz * sp[2] * dz * sp[2];
        if (x < 0 || y < 0 || z < 0 || x >= n0 || y >= n1 || z >= n2 || d2 > p->seed_radius_mm * p->seed_radius_mm) continue;
        size_t v = ((size_t)z * n1 + y) * n0 + x;
        lab[v] = MARK_ORGAN;
        sum += s[v];
        sum2 += (double)s[v] * s[v];
        nb++;
      }
  const double mean = sum / nb, sd = sqrt(fmax(0, sum2 / nb - mean * mean)), tol = fmax(p->k * sd, p->min_tol);
  if (p->sigma_mm > 0) {
    struct gauss_kernel gk[3];
    for (int a = 0; a < 3; a++)
      if ((rc = gauss_kernel_make(img->dim[a] >= 8 ? p->sigma_mm / sp[a] : 0, 3.0, &gk[a]))) return rc;
    float *f1[1] = {s};
    if ((rc = gauss_smooth(f1, 1, img->dim, gk, p->nthreads))) return rc;
  }
  /* the background marker: the in-plane faces and the smoothed values far from the ball's */
  for (int z = 0; z < n2; z++)
    for (int y = 0; y < n1; y++)
      for (int x = 0; x < n0; x++) {
        size_t v = ((size_t)z * n1 + y) * n0 + x;
        if (lab[v]) continue;
        int border = x == 0 || y == 0 || x == n0 - 1 || y == n1 - 1;
        if (border || fabs(s[v] - mean) > tol) lab[v] = MARK_BACKGROUND, nbg++;
      }
  st->seed_mean = mean;
  st->seed_sd = sd;
  st->organ = nb;
  st->background = nbg;
  return 0;
}
