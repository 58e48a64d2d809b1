/* vol: the plain structs every worker stage passes around, a volume of floats and a label mask,
 * each carrying its geometry as one 4x4 voxel-to-patient matrix in DICOM's LPS frame.
 *
 * Frame convention (kept everywhere in tetrapacs): patient coordinates are DICOM LPS millimetres
 * (x to the patient's Left, y to Posterior, z to Superior). NIfTI files store RAS; nii.c converts
 * at the file boundary and nowhere else. Voxel (i, j, k) is column i, row j, slice k; index
 * i + dim[0]*(j + dim[1]*k) (+ dim[0]*dim[1]*dim[2]*t for stack t), i fastest. */
#ifndef VOL_H
#define VOL_H

#include <stddef.h>
#include <stdint.h>

struct volume {
  float *data;             /* owned: vol_free(); dim[0]*dim[1]*dim[2]*dim[3] values */
  int dim[4];              /* i (columns), j (rows), k (slices), t (stacks; 1 for 3-D) */
  double ijk_to_lps[4][4]; /* voxel (i,j,k,1) -> patient LPS mm; row 3 is 0 0 0 1 */
};

struct mask {
  uint8_t *data;           /* owned: mask_free(); dim[0]*dim[1]*dim[2] labels, 0 = background */
  int dim[3];              /* as struct volume */
  double ijk_to_lps[4][4]; /* as struct volume */
};

/* Allocates zeroed data for dim (dim[3] < 1 is taken as 1) and sets an identity geometry.
 * Returns 0, TP_EINVAL (non-positive or overflowing dims) or TP_ENOMEM. */
int vol_alloc(struct volume *v, const int dim[4]);
void vol_free(struct volume *v);             /* frees data; NULL or already-freed is a no-op */
int mask_alloc(struct mask *m, const int dim[3]);
void mask_free(struct mask *m);
/* Bounding box [lo, hi) of the non-zero voxels of a dim[0] x dim[1] x dim[2] uint8 grid, grown by
 * margin[a] voxels on each side and clipped to the grid. Returns 0 or TP_EEMPTY (no voxel set). */
int mask_bbox(const uint8_t *m, const int dim[3], const int margin[3], int lo[3], int hi[3]);

/* Voxels in one 3-D stack. */
static inline size_t vol_nvox3(const int dim[3])
{
  return (size_t)dim[0] * (size_t)dim[1] * (size_t)dim[2];
}

/* The 6-connected neighbours of voxel index v (x fastest) inside the grid, into nb; returns how
 * many (3 to 6). The one neighbour rule of the floods and component labelling. */
static inline int vol_neighbours6(size_t v, const int dim[3], size_t nb[6])
{
  size_t n0 = (size_t)dim[0], n01 = n0 * (size_t)dim[1];
  size_t x = v % n0, y = v / n0 % (size_t)dim[1], z = v / n01;
  int nn = 0;
  if (x > 0) nb[nn++] = v - 1;
  if (x + 1 < n0) nb[nn++] = v + 1;
  if (y > 0) nb[nn++] = v - n0;
  if (y + 1 < (size_t)dim[1]) nb[nn++] = v + n0;
  if (z > 0) nb[nn++] = v - n01;
  if (z + 1 < (size_t)dim[2]) nb[nn++] = v + n01;
  return nn;
}

/* Copies a 4x4 matrix. */
void vol_mat_copy(double dst[4][4], const double src[4][4]);
/* Identity. */
void vol_mat_identity(double m[4][4]);
/* dst = a * b (dst may alias neither). */
void vol_mat_mul(double dst[4][4], const double a[4][4], const double b[4][4]);
/* Inverse of an affine 4x4; returns 0 or TP_EGEOMETRY if singular. */
int vol_mat_invert(double inv[4][4], const double m[4][4]);
/* Applies an affine matrix to a point. */
void vol_mat_apply(const double m[4][4], const double in[3], double out[3]);
/* Column lengths of the 3x3 part: the voxel spacing in mm along i, j, k. */
void vol_spacing(const double m[4][4], double sp[3]);

#endif
