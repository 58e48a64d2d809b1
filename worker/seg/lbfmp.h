/* lbfmp: multiphase LBF - two level-set functions, four phases (Vese & Chan's construction with
 * Li's local fitting energy), for three tissues of a T1 brain, since one level set separates only
 * two.
 *
 * Phases (phi1 > 0 = "GM or WM", phi2 > 0 = "WM"):
 *   H1 H2 -> WM (3),  H1 (1-H2) -> GM (2),  (1-H1)(1-H2) -> CSF (1),
 *   (1-H1) H2 -> the fourth phase: no tissue of the three; it starts empty (the initial labels put
 *   phi2 > 0 only inside phi1 > 0), the same energy may still fill it, and its voxels get the
 *   label of the phase whose global mean intensity is nearest.
 * The evolution is lbf.h's engine with nls = 2 (eq. 23 for each function: the data force of phi1
 * is (e_WM - e_4) H2 + (e_GM - e_CSF)(1 - H2), that of phi2 (e_WM - e_GM) H1 + (e_4 - e_CSF)(1 - H1),
 * plus the length and distance terms of each). */
#ifndef LBFMP_H
#define LBFMP_H

#include <stddef.h>

#include "lbf.h"
#include "vol.h"

/* Three-tissue segmentation of img inside domain (borrowed; NULL = all), started from init
 * (labels 1 CSF, 2 GM, 3 WM, e.g. K-means; borrowed). *out: img's dims and geometry, labels 1..3
 * inside the domain, 0 outside (caller frees: mask_free). Uses p->lambda1 for all four phases.
 * With p->img_scratch, img->data ends scaled to [0, 255].
 * Returns 0, TP_EINVAL, TP_ENOMEM, TP_EEMPTY. */
int lbfmp_segment(const struct volume *img, const struct mask *domain, const struct mask *init,
                  const struct lbf_params *p, struct mask *out, struct lbf_stats *st, char *err,
                  size_t errlen);

#endif
