/* rgrow: seeded region growing with local statistics (the paper's Figs. 1-2; the ct-organ
 * profile's start).
 *
 * Each voxel is judged by its local mean (the average of the box of half-width mean_radius_mm
 * around it, which tames CT noise; rounded to whole voxels per axis, so none on a grid coarser
 * than twice that), against the region's
 * statistics: the first pass uses the mean and standard deviation (seed_robust: of its majority
 * tissue) of local means in a ball of seed_radius_mm around the seed (widened until it holds 19
 * voxels: 7 on a 5 mm grid), each later pass those of the region the previous pass grew (a
 * "confidence connected" scheme). A voxel joins when it is 6-connected to the region and |local
 * mean - mean| <= max(k sd, min_tol). Adaptive (adapt_radius_mm > 0): from the second pass on,
 * "mean" is not the region's one mean but its local trend, the mean of the last pass's region
 * within a box of half-width adapt_radius_mm around the voxel the candidate is reached from (a
 * voxel new in this pass passes on the trend of the one it was reached from), and the passes go on
 * until the region stops growing (at most max_passes); the band's half-width then comes from the
 * residuals about the trend (of the region's interior where there is no box: the partial-volume
 * rim left out). An organ whose density drifts slowly across it (two perfusion territories of a
 * liver, 30 HU apart, joined by a gradient of about 2 HU/mm) is then grown whole from a seed in
 * either part, where the one mean grows the seed's part only; an edge (a density step within a few
 * mm) still stops it, as the trend on the region's side of the edge is the organ's.
 * Deterministic (breadth-first from the seed in a fixed neighbour order). */
#ifndef RGROW_H
#define RGROW_H

#include <stddef.h>
#include <stdint.h>

#include "vol.h"

struct rgrow_params {
  double k;               /* acceptance in standard deviations; default 3.5 */
  double min_tol;         /* floor of the acceptance half-width, intensity units; default 10 */
  double seed_radius_mm;  /* ball for the first statistics; default 5 (widened to 19 voxels) */
  int passes;             /* growing passes (statistics re-estimated between); default 3 */
  size_t max_voxels;      /* 0 = no limit; growth stops there (the region is still returned) */
  double mean_radius_mm;  /* half-width of the local-mean box; default 2 (rounded to voxels, 0 = none) */
  double adapt_radius_mm; /* half-width of the local-trend box; default 0 (off: the one mean) */
  int max_passes;         /* adaptive: pass cap (the passes run while the region grows); 12 */
  int seed_robust;        /* 1: the first statistics are those of the ball's values near its
                             median (its majority tissue: rgrow_seed_stats); default 0 (all) */
};

void rgrow_params_default(struct rgrow_params *p);

/* Grows from voxel seed (i, j, k) of img inside domain (borrowed; NULL = all). *out gets img's
 * dims and geometry, label 1 for the region (caller frees: mask_free). mean/sd (may be NULL) get
 * the final statistics, growth (may be NULL) what the last pass added to the region as a share
 * of the region before it (0 when the region stopped growing: an adaptive growth whose last pass
 * still added much had not stopped at its pass cap). Returns 0, TP_ESEED (seed outside the grid
 * or domain), TP_ENOMEM. */
int rgrow_segment(const struct volume *img, const struct mask *domain, const int seed[3],
                  const struct rgrow_params *p, struct mask *out, double *mean, double *sd,
                  double *growth, char *err, size_t errlen);

/* lm (img's voxel count, caller's) gets the local means rgrow_segment judges voxels by: the box
 * of half-width p->mean_radius_mm, rounded to whole voxels per axis (none where the voxel is
 * wider than twice it). Returns 0 or TP_ENOMEM. */
int rgrow_local_means(const struct volume *img, const struct rgrow_params *p, float *lm);

/* The first statistics rgrow_segment starts from at voxel seed: mean and s.d. of lm (n[0] x n[1]
 * x n[2], spacing sp) over the voxels of dom (borrowed; NULL = all) in the ball of
 * seed_radius_mm, widened on a coarse grid until it holds enough voxels; robust: the mean and
 * s.d. of the ball's values within 3 x 1.4826 x their median absolute deviation (3 s.d. of normal
 * noise) of their median, which a minority of another tissue in the ball does not move. Returns 0
 * or TP_ENOMEM. */
int rgrow_seed_stats(const float *lm, const int n[3], const double sp[3], const uint8_t *dom, const int seed[3],
                     double seed_radius_mm, int robust, double *mean, double *sd);

/* The half-widths br[a] (voxels) of the local-mean box rgrow_segment uses on img's grid: the
 * voxels within mean_radius_mm along each axis, 0 (the voxel alone) where a voxel is wider than
 * twice mean_radius_mm. */
void rgrow_box_radii(const struct volume *img, const struct rgrow_params *p, int br[3]);

/* Box mean of half-widths r[a] (voxels) of in (n[0] x n[1] x n[2]) into out (may be in), the box
 * cut at the grid's border (the mean of the voxels inside it). Returns 0 or TP_ENOMEM. */
int rgrow_box_mean(const float *in, const int n[3], const int r[3], float *out);

#endif
