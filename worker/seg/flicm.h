/* flicm: fuzzy C-means with local spatial and grey-level information (FLICM; Krinidis and
 * Chatzis 2010, IEEE TIP 19(5); the paper's Fig. 17), the FCM that holds up under noise.
 *
 * The objective adds to FCM's u_ki^m ||x_i - v_k||^2 the fuzzy factor (their eq. 17)
 *   G_ki = sum_{j in N_i, j != i} 1 / (d_ij + 1) * (1 - u_kj)^m * ||x_j - v_k||^2
 * with d_ij the Euclidean distance in voxel indices; no tuning parameter. Memberships
 * u_ki = 1 / sum_l ((|x_i - v_k|^2 + G_ki) / (|x_i - v_l|^2 + G_li))^(1/(m-1)) (eq. 19, G from
 * the previous iteration's memberships) and centres v_k = sum_i u_ki^m x_i / sum_i u_ki^m
 * (eq. 20). The neighbourhood is the 3-D 26-neighbourhood (the paper's 3 x 3 window extended to
 * the volume's third axis, d_ij = 1, sqrt 2, sqrt 3) restricted to the domain. Starts from FCM's
 * centres (clus.h, histogram, deterministic); sums are taken per z slice and added in slice order,
 * so the result does not depend on the thread count. Labels 1..k in increasing centre order. */
#ifndef FLICM_H
#define FLICM_H

#include <stddef.h>

#include "vol.h"

struct flicm_params {
  int k;           /* clusters, 2..CLUS_MAXK */
  double m;        /* fuzzifier, > 1; default 2 */
  int max_iter;    /* default 60 */
  double tol;      /* stop when no centre moves more than tol * range; default 1e-4 */
  int nthreads;    /* 0 = tpool_default_threads() */
};

void flicm_params_default(struct flicm_params *p);

struct flicm_result {
  int k;
  double centre[8];   /* increasing */
  int iterations;
  int converged;      /* 1: stopped by tol, 0: by max_iter */
};

/* Clusters img's voxels inside domain (borrowed; NULL = all; non-zero = in). *out gets img's dims
 * and geometry with labels 1..k (largest membership) inside the domain, 0 outside (caller frees:
 * mask_free); res may be NULL. Returns 0, TP_EINVAL, TP_ENOMEM or TP_EEMPTY. */
int flicm_segment(const struct volume *img, const struct mask *domain, const struct flicm_params *p,
                  struct mask *out, struct flicm_result *res, char *err, size_t errlen);

#endif
