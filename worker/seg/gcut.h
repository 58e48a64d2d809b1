/* gcut: seeded binary graph cut (the source paper's Fig. 3): n-links between neighbouring voxels,
 * t-links to the source (the organ, from the seed) and the sink (the background), the minimum cut
 * by the Boykov-Kolmogorov max-flow algorithm over a 6- or 26-neighbourhood in 3-D. The energy,
 * the seeds' regions and the weights are described in gcut.c and docs/algorithms.md. */
#ifndef GCUT_H
#define GCUT_H

#include <stddef.h>

#include "vol.h"

struct gcut_params {
  double lo, hi;          /* intensity window (lo < hi) applied first; default 0, 0 = none */
  int nthreads;           /* threads of the stages that have them; 0 = default */
};

void gcut_params_default(struct gcut_params *p);

struct gcut_stats {
  double flow;                      /* the maximum flow = the cut's cost */
  long long source_seeds, sink_seeds; /* voxels tied to the source / the sink */
};

/* Segments the organ holding voxel seed (i, j, k) of img (borrowed). *out gets img's dims and
 * geometry, label 1 for the organ (caller frees: mask_free); st may be NULL. Returns 0, TP_ESEED
 * (seed outside the grid), TP_EINVAL, TP_ENOMEM, TP_EEMPTY; err says why. */
int gcut_segment(const struct volume *img, const int seed[3], const struct gcut_params *p,
                 struct mask *out, struct gcut_stats *st, char *err, size_t errlen);

#endif
