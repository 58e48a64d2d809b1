/* wshed: marker-controlled watershed on the gradient magnitude (the paper's Fig. 18; Meyer's
 * flooding), one organ from a seed as a binary mask.
 *
 * The image (clamped to [lo, hi] when lo < hi) is smoothed with a Gaussian of sigma_mm and its
 * gradient magnitude (central differences, per mm) quantised to WSHED_LEVELS levels. Two markers,
 * mark.h's: the organ, a ball of seed_radius_mm around the seed; the background, the grid's four
 * in-plane faces and the voxels whose smoothed value lies farther than max(k sd, min_tol) from the
 * ball's mean. With only these two markers the flooding cannot
 * over-segment: every voxel joins the marker whose flood reaches it first through the lowest
 * gradient, so the boundary lies on the gradient's ridge between them. Flooding is a bucket queue,
 * first in first out within a level, over 6-neighbours: deterministic. The organ's flood is
 * connected (it grows from one ball); background markers inside it (noise outliers) stay holes
 * here, and seg.c fills them. */
#ifndef WSHED_H
#define WSHED_H

#include <stddef.h>

#include "vol.h"

#define WSHED_LEVELS 4096

struct wshed_params {
  double seed_radius_mm;  /* organ marker ball; default 3 */
  double sigma_mm;        /* smoothing before the gradient; default 1 */
  double k, min_tol;      /* background marker: |value - seed mean| > max(k sd, min_tol); 5, 10 */
  double lo, hi;          /* intensity window (lo < hi) applied first; default 0, 0 = none */
  int nthreads;           /* smoothing threads; 0 = default */
};

void wshed_params_default(struct wshed_params *p);

struct wshed_stats {
  double seed_mean, seed_sd;
  long long organ_marker, background_marker;  /* voxels */
};

/* Segments the organ holding voxel seed (i, j, k) of img (borrowed). *out gets img's dims and
 * geometry, label 1 for the organ (caller frees: mask_free); st may be NULL. Returns 0, TP_ESEED
 * (seed outside the grid), TP_EINVAL, TP_ENOMEM, TP_EEMPTY. */
int wshed_segment(const struct volume *img, const int seed[3], const struct wshed_params *p,
                  struct mask *out, struct wshed_stats *st, char *err, size_t errlen);

#endif
