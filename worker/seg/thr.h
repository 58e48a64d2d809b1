/* thr: histogram thresholds - Otsu's between-class variance, Kapur's maximum entropy, the paper's
 * fuzzy weighted entropy (fwe.h) and Cheng's fuzzy entropy - with one threshold (2 classes) or two
 * (3 classes), found by exhaustive search over THR_BINS bins of the domain's intensity range.
 * Baselines of the paper (Table 15 compares fwe with Cheng and Kapur) and the start of the
 * ct-bone profile. */
#ifndef THR_H
#define THR_H

#include <stddef.h>

#include "vol.h"

#define THR_BINS 256

enum thr_method { THR_OTSU, THR_KAPUR, THR_FWE, THR_CHENG };

/* Thresholds t[0] < t[1] (nclasses - 1 of them, nclasses 2 or 3) in intensity units for img's
 * voxels inside domain (borrowed; NULL = all). Class 1 is x < t[0], class 2 t[0] <= x < t[1]
 * (or all the rest), class 3 x >= t[1]; with one threshold t[1] = DBL_MAX. abc (NULL: not wanted)
 * gets fwe's and cheng's membership parameters a < b < c in intensity units (fwe.h; the centres
 * of their bins, the thresholds where the memberships cross 0.5), 0 0 0 for otsu and kapur.
 * Returns 0, TP_EINVAL, TP_EEMPTY or TP_ENOMEM. */
int thr_find(const struct volume *img, const struct mask *domain, enum thr_method m, int nclasses,
             double t[2], double abc[3]);

/* Labels 1..nclasses by the thresholds inside the domain, 0 outside. *out gets img's dims and
 * geometry (caller frees: mask_free). */
int thr_segment(const struct volume *img, const struct mask *domain, enum thr_method m, int nclasses,
                struct mask *out, double t[2], double abc[3]);

#endif
