/* nii: NIfTI-1 single-file reading and writing (.nii, or .nii.gz through zlib).
 *
 * The one place where tetrapacs converts between its LPS patient frame (struct volume) and NIfTI's
 * RAS: on write, sform = diag(-1,-1,1,1) * ijk_to_lps, with the qform the nearest rigid version
 * (exact unless the grid is sheared, e.g. by gantry tilt); on read the sform is used when
 * sform_code > 0, else the qform, else pixdim alone. */
#ifndef NII_H
#define NII_H

#include <stddef.h>

#include "vol.h"

enum nii_dtype { NII_UINT8 = 2, NII_INT16 = 4, NII_INT32 = 8, NII_FLOAT32 = 16, NII_FLOAT64 = 64,
                 NII_INT8 = 256, NII_UINT16 = 512, NII_UINT32 = 768 };

/* Writes v (3-D, or 4-D when v->dim[3] > 1) as dtype NII_FLOAT32 or NII_INT16 (values rounded and
 * clamped; the caller chooses int16 only when the values are integral and in range). A path
 * ending in ".gz" is compressed. Returns 0 or TP_EIO / TP_EINVAL; err (may be NULL) says why. */
int nii_write_volume(const char *path, const struct volume *v, int dtype, char *err, size_t errlen);
/* Streaming writer, for a volume that is never held whole: open with its dim (dim[3] < 1 taken
 * as 1), geometry and dtype (NII_FLOAT32 or NII_INT16), put the voxels in file order (i fastest,
 * then j, k, t) in pieces of any size, close. The bytes are those nii_write_volume writes for the
 * same values. put refuses with TP_ERANGE, writing nothing of that piece, when dtype is NII_INT16
 * and a value is not an integer in range (the caller then starts again as float). close returns
 * TP_EINVAL if fewer voxels were put than the header says (the file is removed), TP_EIO on a write
 * error; abort closes and removes the file. Either frees w. */
struct nii_writer;
int nii_writer_open(const char *path, const int dim4[4], const double ijk_to_lps[4][4], int dtype,
                    struct nii_writer **w, char *err, size_t errlen);
int nii_writer_put(struct nii_writer *w, const float *v, size_t n, char *err, size_t errlen);
int nii_writer_close(struct nii_writer *w, char *err, size_t errlen);
void nii_writer_abort(struct nii_writer *w);

/* Writes a uint8 label mask; descrip (NULL: "tetrapacs") goes into the header's description
 * field, cut to its 79 characters (segment's: pipe_mask_descrip). */
int nii_write_mask(const char *path, const struct mask *m, const char *descrip, char *err, size_t errlen);

/* Reads any scalar datatype into floats (scl_slope/scl_inter applied), all time points.
 * *out is filled (caller frees with vol_free). Returns 0, TP_ENOENT, TP_EIO or TP_ENIFTI. */
int nii_read_volume(const char *path, struct volume *out, char *err, size_t errlen);
/* The header's description field (descrip) of a NIfTI-1 file, NUL-terminated. Returns 0,
 * TP_ENOENT, TP_EIO or TP_ENIFTI. */
int nii_read_descrip(const char *path, char out[80], char *err, size_t errlen);
/* Reads a 3-D label image (integer values 0..255; non-integral or out-of-range is TP_ENIFTI). */
int nii_read_mask(const char *path, struct mask *out, char *err, size_t errlen);

/* Whether the integral float values of v fit int16 exactly (so int16 loses nothing). */
int nii_fits_int16(const struct volume *v);

#endif
