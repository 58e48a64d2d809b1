/* clus: intensity clustering baselines - K-means, fuzzy C-means (FCM) and kernel FCM (KFCM, with a
 * Gaussian kernel) - over the voxels of a domain; the paper's comparison methods (Tables 13-14) and
 * initialisations for the level sets.
 *
 * All three work on the domain's intensity histogram (CLUS_BINS bins between its minimum and
 * maximum; each bin a weighted sample at its centre), which is exact up to the bin width (1/4096
 * of the range) and makes an iteration cost the same for any volume size. Centres start at the
 * (c + 0.5)/k quantiles, so the result is deterministic; labels are 1..k in increasing centre
 * order (for a T1 brain with k = 3: 1 CSF, 2 GM, 3 WM). */
#ifndef CLUS_H
#define CLUS_H

#include <stddef.h>

#include "vol.h"

#define CLUS_MAXK 8
#define CLUS_BINS 4096

enum clus_method { CLUS_KMEANS, CLUS_FCM, CLUS_KFCM };

struct clus_params {
  enum clus_method method;
  int k;                /* clusters, 2..CLUS_MAXK */
  double m;             /* fuzzifier (FCM, KFCM), > 1; default 2 */
  double kernel_sigma;  /* KFCM: Gaussian kernel K(x,v) = exp(-(x-v)^2 / sigma^2); 0 = the
                           domain's intensity standard deviation */
  int max_iter;         /* default 300 */
  double tol;           /* stop when no centre moves more than tol * range; default 1e-6 */
};

void clus_params_default(struct clus_params *p);

struct clus_result {
  int k;
  double centre[CLUS_MAXK];   /* increasing */
  int iterations;
};

/* Clusters img's voxels inside domain (borrowed; NULL = all; non-zero = in). *out gets img's dims
 * and geometry with labels 1..k inside the domain, 0 outside (caller frees: mask_free); res may be
 * NULL. Voxels are assigned to the nearest centre (K-means) or the largest membership (FCM, KFCM).
 * Returns 0, TP_EINVAL, TP_ENOMEM or TP_EEMPTY. */
int clus_segment(const struct volume *img, const struct mask *domain, const struct clus_params *p,
                 struct mask *out, struct clus_result *res, char *err, size_t errlen);

#endif
