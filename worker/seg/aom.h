/* aom: the area (volume) overlap measure of eq. 26, AOM = 2 |A n B| / (|A| + |B|) per label (the
 * Dice coefficient), between two label images on different grids: B is mapped onto A's grid
 * through both geometries (A's voxel centre -> LPS mm -> B's voxel, nearest neighbour), so masks
 * written in DICOM LPS and references in NIfTI RAS compare voxel by voxel. The same mapping
 * (aom_resample) brings a mask back to a series' original grid. */
#ifndef AOM_H
#define AOM_H

#include <stddef.h>

#include "vol.h"

struct aom_result {
  int label;
  size_t na, nb, nab;   /* voxels of the label in A, in B mapped onto A, in both */
  double aom;           /* 2 nab / (na + nb); 1 when both are empty */
};

/* Nearest-neighbour resampling of src onto the grid (dims, geometry) of like: *out gets like's dims
 * and geometry (caller frees: mask_free); voxels that fall outside src get 0. Returns 0,
 * TP_EGEOMETRY (singular src geometry) or TP_ENOMEM. */
int aom_resample(const struct mask *src, const int dim[3], const double ijk_to_lps[4][4],
                 struct mask *out);

/* AOM of each labels[i] (i < n) between a and b (mapped onto a). res[i] filled. A label value of
 * -1 means "any non-zero label" (whole foreground). Returns 0, TP_EGEOMETRY or TP_ENOMEM. */
int aom_compute(const struct mask *a, const struct mask *b, const int *labels, int n,
                struct aom_result *res);

#endif
