/* worker_niicopy: reads a NIfTI-1 file with nii_read_volume and writes it back with
 * nii_write_volume as float32, so that tests/data/volume_nii.py can compare io/nii.c's reading
 * (datatypes, scaling, sform/qform, byte order, gzip) and writing with nibabel's.
 * usage: worker_niicopy IN.nii[.gz] OUT.nii[.gz]   (exit status: tp_err_exit of the error) */
#include <stdio.h>

#include "nii.h"
#include "tp_err.h"

int main(int argc, char **argv)
{
  struct volume v;
  char err[512];
  if (argc != 3) {
    fprintf(stderr, "usage: worker_niicopy IN OUT\n");
    return tp_err_exit(TP_EINVAL);
  }
  int rc = nii_read_volume(argv[1], &v, err, sizeof err);
  if (!rc) rc = nii_write_volume(argv[2], &v, NII_FLOAT32, err, sizeof err);
  if (rc) fprintf(stderr, "worker_niicopy: %s\n", err);
  vol_free(&v);
  return tp_err_exit(rc);
}
