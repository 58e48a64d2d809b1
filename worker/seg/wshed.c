/* wshed: marker-controlled watershed (see wshed.h). Meyer's flooding with a hierarchical queue:
 * WSHED_LEVELS FIFO lists threaded through one next[] array, a voxel queued once, when it takes
 * its label, at the level max(its gradient, the level being flooded). */
#include "wshed.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "mark.h"
#include "tp_err.h"

#define NONE UINT32_MAX

void wshed_params_default(struct wshed_params *p)
{
  p->seed_radius_mm = 3;
  p->sigma_mm = 1;
  p->k = 5; /* markers are certain background: a false one inside the organ takes a basin */
  p->min_tol = 10;
  p->lo = p->hi = 0;
  p->nthreads = 0;
}

int wshed_segment(const struct volume *img, const int seed[3], const struct wshed_params *p,
                  struct mask *out, struct wshed_stats *st, char *err, size_t errlen)
{
  memset(out, 0, sizeof *out);
  const int n0 = img->dim[0], n1 = img->dim[1], n2 = img->dim[2];
  size_t N = vol_nvox3(img->dim), pl = (size_t)n0 * n1;
  float *s = NULL;
  uint16_t *lev = NULL;
  uint32_t *next = NULL, head[WSHED_LEVELS], tail[WSHED_LEVELS];
  uint8_t *lab = NULL;
  int rc;
  if (!img->data || !(p->seed_radius_mm >= 0) || !(p->sigma_mm >= 0) || N >= NONE)
    return tp_fail(err, errlen, TP_EINVAL, "watershed: invalid parameters");
  for (int a = 0; a < 3; a++)
    if (seed[a] < 0 || seed[a] >= img->dim[a])
      return tp_fail(err, errlen, TP_ESEED, "watershed: seed voxel outside the grid");
  s = malloc(sizeof(float) * N);
  lev = malloc(sizeof(uint16_t) * N);
  next = malloc(sizeof(uint32_t) * N);
  lab = malloc(N);
  if (!s || !lev || !next || !lab) { rc = TP_ENOMEM; goto fail; }
  /* the two markers (mark.h): the seed ball (label 1) and the background (label 2) */
  struct mark_params mp = {p->lo, p->hi, p->seed_radius_mm, p->sigma_mm, p->k, p->min_tol, p->nthreads};
  struct mark_stats ms;
  if ((rc = mark_seeds(img, seed, &mp, s, lab, &ms))) goto fail;
  if (!ms.background) { rc = tp_fail(err, errlen, TP_EEMPTY, "watershed: no background marker"); goto fail; }
  double sp[3];
  vol_spacing(img->ijk_to_lps, sp);
  /* gradient magnitude, per mm (one-sided at the faces); next[] holds it as a float for now */
  float *g = (float *)next, gmax = 0;
  for (int z = 0; z < n2; z++)
    for (int y = 0; y < n1; y++)
      for (int x = 0; x < n0; x++) {
        size_t v = ((size_t)z * n1 + y) * n0 + x;
        double gx = ((x < n0 - 1 ? s[v + 1] : s[v]) - (x > 0 ? s[v - 1] : s[v])) / ((1 + (x > 0 && x < n0 - 1)) * sp[0]);
        double gy = ((y < n1 - 1 ? s[v + n0] : s[v]) - (y > 0 ? s[v - n0] : s[v])) / ((1 + (y > 0 && y < n1 - 1)) * sp[1]);
        double gz = n2 < 2 ? 0 : ((z < n2 - 1 ? s[v + pl] : s[v]) - (z > 0 ? s[v - pl] : s[v])) / ((1 + (z > 0 && z < n2 - 1)) * sp[2]);
        g[v] = (float)sqrt(gx * gx + gy * gy + gz * gz);
        if (g[v] > gmax) gmax = g[v];
      }
  double q = gmax > 0 ? (WSHED_LEVELS - 1) / (double)gmax : 0;
  for (size_t v = 0; v < N; v++) lev[v] = (uint16_t)lround(g[v] * q);
  /* flooding: the markers enter at level 0, so their neighbours are queued at their own levels */
  for (int l = 0; l < WSHED_LEVELS; l++) head[l] = tail[l] = NONE;
#define PUSH(v, l)                                 \
  do {                                             \
    uint32_t v_ = (uint32_t)(v);                   \
    int l_ = (l);                                  \
    next[v_] = NONE;                               \
    if (tail[l_] == NONE) head[l_] = v_;           \
    else next[tail[l_]] = v_;                      \
    tail[l_] = v_;                                 \
  } while (0)
  for (size_t v = 0; v < N; v++)
    if (lab[v]) PUSH(v, 0);
  for (int cur = 0; cur < WSHED_LEVELS;) {
    uint32_t v = head[cur];
    if (v == NONE) { cur++; continue; }
    head[cur] = next[v];
    if (head[cur] == NONE) tail[cur] = NONE;
    size_t nbv[6];
    int nn = vol_neighbours6(v, img->dim, nbv);
    for (int k = 0; k < nn; k++) {
      size_t w = nbv[k];
      if (lab[w]) continue;
      lab[w] = lab[v];
      PUSH(w, lev[w] > cur ? lev[w] : cur);
    }
  }
#undef PUSH
  if ((rc = mask_alloc(out, img->dim))) goto fail;
  vol_mat_copy(out->ijk_to_lps, img->ijk_to_lps);
  long long n1v = 0;
  for (size_t v = 0; v < N; v++) n1v += out->data[v] = lab[v] == 1;
  if (st) {
    st->seed_mean = ms.seed_mean;
    st->seed_sd = ms.seed_sd;
    st->organ_marker = ms.organ;
    st->background_marker = ms.background;
  }
  rc = n1v ? 0 : TP_EEMPTY;
  if (rc) mask_free(out);
fail:
  free(s);
  free(lev);
  free(next);
  free(lab);
  return rc;
}
