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
  int k;               /* classes, 2..8; default 3 */
  double beta;         /* Potts weight: the log-prior cost of one 6-neighbour with another label,
                          >= 0; default 0.8 */
  double bias_fwhm_mm; /* the bias field's smoothness: FWHM (mm) of its Gaussian low-pass; 0 = no
                          field; default 20 */
  int max_iter;        /* EM iterations (sweeps, means/variances, field), >= 1; default 20 */
  int sweeps;          /* mean-field sweeps per EM iteration, >= 1; default 2 */
  int pooled_var;      /* 1 = one variance for all classes (the noise's; default), 0 = one each */
  double tol;          /* stop when at most tol of the domain changed label in an iteration;
                          default 1e-3 */
  int nthreads;        /* 0 = tpool_default_threads() */
};

void mrf_params_default(struct mrf_params *p);

struct mrf_result {
  int k;
  double centre[8];   /* class means (bias-corrected), increasing */
  double sd[8];       /* class standard deviations, in centre's order */
  double bias_min, bias_max; /* the field's range over the domain (1 = none; mean 1) */
  double bias_fwhm_mm; /* the field's smoothness used (0: no field) */
  int bias_grid[3];   /* the field's block grid, the blocks along each axis it is estimated on
                         (0 0 0: no field) */
  int iterations;     /* EM iterations run */
  int sweeps;         /* mean-field sweeps run in all (iterations x the sweeps per iteration) */
  int converged;      /* 1 = stopped by tol, 0 = by max_iter */
  double changed;     /* fraction of the domain that changed label in the last iteration */
};

/* Classifies img's voxels inside domain (borrowed; NULL = all; non-zero = in). *out gets img's
 * dims and geometry with labels 1..k inside the domain, 0 outside (caller frees: mask_free); res
 * may be NULL. Returns 0, TP_EINVAL, TP_ENOMEM or TP_EEMPTY; err says why. */
int mrf_segment(const struct volume *img, const struct mask *domain, const struct mrf_params *p,
                struct mask *out, struct mrf_result *res, char *err, size_t errlen);

#endif
