/* mrf: the classical hidden Markov random field tissue classifier with a bias field (the model of
 * FSL FAST: Zhang, Brady and Smith 2001): Gaussian classes, a Potts prior over the neighbourhood,
 * a smooth multiplicative bias field, estimated by EM. A baseline beside the LBF (issue 17);
 * the model, its constants and its solver are in mrf.c and docs/algorithms.md. Labels 1..k in
 * increasing class-mean order. Deterministic, independent of the thread count. */
#ifndef MRF_H
#define MRF_H

#include <stddef.h>

#include "vol.h"

struct mrf_params {
  int k;           /* classes, 2..8 */
  int nthreads;    /* 0 = tpool_default_threads() */
};

void mrf_params_default(struct mrf_params *p);

struct mrf_result {
  int k;
  double centre[8];   /* class means (bias-corrected), increasing */
  int iterations;
};

/* Classifies img's voxels inside domain (borrowed; NULL = all; non-zero = in). *out gets img's
 * dims and geometry with labels 1..k inside the domain, 0 outside (caller frees: mask_free); res
 * may be NULL. Returns 0, TP_EINVAL, TP_ENOMEM or TP_EEMPTY; err says why. */
int mrf_segment(const struct volume *img, const struct mask *domain, const struct mrf_params *p,
                struct mask *out, struct mrf_result *res, char *err, size_t errlen);

#endif
