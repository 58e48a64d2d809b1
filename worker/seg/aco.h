/* aco: the source paper's improved ant-colony pixel clustering (its eqs. 3-12), k tissue classes
 * inside a domain. The method's full description, the constants the paper leaves unstated and how
 * it runs on a 256^3 volume in minutes are in aco.c and docs/algorithms.md. Deterministic for a
 * given seed and independent of the thread count. Labels 1..k in increasing centre order. */
#ifndef ACO_H
#define ACO_H

#include <stddef.h>

#include "vol.h"

struct aco_params {
  int k;                 /* clusters, 2..8 */
  unsigned long seed;    /* the random choices' seed (--random-seed); default 1 */
  int nthreads;          /* 0 = tpool_default_threads() */
};

void aco_params_default(struct aco_params *p);

struct aco_result {
  int k;
  double centre[8];      /* grey-value centres, increasing */
  int iterations;
};

/* Clusters img's voxels inside domain (borrowed; NULL = all; non-zero = in). *out gets img's dims
 * and geometry with labels 1..k inside the domain, 0 outside (caller frees: mask_free); res may be
 * NULL. Returns 0, TP_EINVAL, TP_ENOMEM or TP_EEMPTY; err says why. */
int aco_segment(const struct volume *img, const struct mask *domain, const struct aco_params *p,
                struct mask *out, struct aco_result *res, char *err, size_t errlen);

#endif
