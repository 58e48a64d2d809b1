/* mark: the seeded methods' markers from one click (the watershed's markers, the graph cut's hard
 * constraints): the organ, a ball of seed_radius_mm around the seed; the background, the voxels
 * on the grid's four in-plane faces (i or j first or last; not the first and last slices, which a
 * CT slab often takes through the organ itself: the shared CT's 20 slices cut the spleen) and
 * those whose smoothed value lies farther than max(k sd, min_tol) from the ball's mean, mean and
 * sd of the ball's values before smoothing (the smoothed ones have a far smaller sd inside the
 * ball than across the organ: the noise is correlated over the ball). The image is clamped to
 * [lo, hi] when lo < hi, then smoothed by a Gaussian of sigma_mm (0 = none); the smoothed image
 * is returned for the method to work on. A pure stage: no I/O. */
#ifndef MARK_H
#define MARK_H

#include <stddef.h>
#include <stdint.h>

#include "vol.h"

enum { MARK_FREE = 0, MARK_ORGAN = 1, MARK_BACKGROUND = 2 };

struct mark_params {
  double lo, hi;          /* intensity window (lo < hi) applied first; 0, 0 = none */
  double seed_radius_mm;  /* the organ marker's ball (>= 0) */
  double sigma_mm;        /* smoothing (>= 0; 0 = none) */
  double k, min_tol;      /* background: |smoothed value - ball mean| > max(k sd, min_tol) (>= 0) */
  int nthreads;           /* smoothing threads; 0 = default */
};

struct mark_stats {
  double seed_mean, seed_sd;   /* of the ball's values, windowed, unsmoothed */
  long long organ, background; /* marker voxels */
};

/* Markers of img (borrowed) about voxel seed (inside the grid: the caller checks). s (the voxel
 * count of floats, caller's) gets the windowed, smoothed image; lab (as many bytes, caller's)
 * MARK_ORGAN, MARK_BACKGROUND or MARK_FREE per voxel; st gets the ball's statistics and the
 * counts (the caller decides what no background marker means). Returns 0, TP_EINVAL (the
 * smoothing's kernel), TP_ENOMEM. */
int mark_seeds(const struct volume *img, const int seed[3], const struct mark_params *p, float *s, uint8_t *lab,
               struct mark_stats *st);

#endif
