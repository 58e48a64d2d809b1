/* series: DICOM files of one series -> one struct volume with its exact geometry.
 *
 * Assembly, in order: expand directories; read every header (dcm.h, no pixels); refuse mixed
 * series; expand multi-frame files and Siemens mosaics into 2-D images; split images into stacks
 * (EchoNumbers, ImageType, TemporalPositionIdentifier, then AcquisitionNumber and finally
 * InstanceNumber order only where positions still repeat); sort each stack by position along the
 * slice normal (IOP row x column, dotted with IPP) - never by InstanceNumber or file name; check
 * the slice steps (uniform, or refused / resampled by option); detect gantry tilt; build the
 * voxel-to-LPS matrix from IOP, PixelSpacing, the first IPP and the measured slice step; then decode
 * each needed file once, in place, applying Rescale Slope/Intercept (eq. 1: HU for CT).
 *
 * Geometry: voxel (i, j, k) is column i, row j of slice k in ascending position along the normal.
 * Column i of the matrix is IOP's row direction times the column spacing (PixelSpacing[1]),
 * column j the column direction times PixelSpacing[0], column k the mean step between consecutive
 * slice positions (so a tilted gantry gives a sheared, still exact, grid). */
#ifndef SERIES_H
#define SERIES_H

#include <stddef.h>

#include "vol.h"

/* Loads one series (inputs: a directory, or files of one series) into a 3-D volume in physical
 * units (Rescale Slope/Intercept applied: HU for CT), the first stack, geometry in ijk_to_lps (LPS).
 * *out is filled; caller frees it with vol_free. Returns 0 or a TP_E* code; err says why. */
int series_load_volume(const char *const *inputs, int ninputs, struct volume *out, char *err, size_t errlen);

/* Where planes go instead of a volume held whole (series_opts.sink). begin is called once with
 * the volume's dim and geometry, then plane once per 2-D plane in file order (p = k + dim[2] * t,
 * p = 0, 1, ...) with dim[0] * dim[1] values, borrowed for the call only. A non-zero return
 * stops the load and is returned by series_load. */
struct series_sink {
  int (*begin)(void *ctx, const int dim[4], const double ijk_to_lps[4][4], char *err, size_t errlen);
  int (*plane)(void *ctx, int p, const float *values, char *err, size_t errlen);
  void *ctx;
};

struct series_opts {
  int all_stacks;        /* 1: every stack as a time point (4-D); they must share their positions */
  int resample_spacing;  /* 1: non-uniform slice steps are resampled linearly to the median step;
                            0: refused with TP_ESPACING */
  double spacing_tol;    /* relative tolerance on slice steps (default 0.01, at least 0.001 mm) */
  int threads;           /* files read and decoded in parallel (at most SERIES_MAX_THREADS): 0 =
                            tpool_idle_threads() ($TP_WORKER_THREADS if set, else the online CPUs
                            left idle by the load, at least 1); 1 = serial */
  const char *series_uid;  /* NULL or "": the inputs must hold one series (else TP_ESERIES listing
                            them); set: only that series' files are kept (--series UID) */
  int philips_display;   /* 1: Philips values as displayed (Rescale only); 0 (default): the
                            scanner's floating-point values, (v RS + RI) / (RS SS) with the private
                            ScaleSlope SS, as dcm2niix writes them */
  const struct series_sink *sink; /* NULL: fill *out. Else *out stays empty and the planes go to the
                            sink: decoded a few at a time (one per thread) when every file holds
                            one image and no resampling is needed, so the volume is never held
                            whole; otherwise (mosaics, multi-frame, resampling) loaded whole first */
};

#define SERIES_MAX_THREADS 8

#define SERIES_MAX_STACKS 64

struct series_stack {
  int echo, temporal, acquisition; /* DCM_NONE when absent */
  char image_type[96];
  int nslices;
};

struct series_report {
  int nfiles;              /* DICOM files read */
  int nskipped;            /* non-DICOM files skipped inside directories */
  int nduplicates;         /* files dropped because their SOPInstanceUID was already read */
  int nimages;             /* 2-D images after multi-frame / mosaic expansion */
  int nslices;             /* slices in the volume (after any resampling) */
  int nstacks;             /* stacks found (the first is loaded unless all_stacks) */
  struct series_stack stacks[SERIES_MAX_STACKS]; /* the first min(nstacks, SERIES_MAX_STACKS) */
  int mosaic;              /* slices per mosaic (0: not a mosaic) */
  int multiframe;          /* frames in a multi-frame file (0: single-frame files) */
  char tsuid[68];          /* transfer syntax of the first file */
  char modality[20];
  char photometric[20];
  char series_uid[68];
  int monochrome1_inverted; /* MONOCHROME1 without a Rescale: values inverted to MONOCHROME2 */
  int rescaled;            /* Rescale Slope/Intercept present */
  double slope, intercept; /* those of the first file (its DICOM Rescale) */
  const char *scaling;     /* static: "none", "rescale" (the DICOM Rescale), "philips-precise"
                              ((v RS + RI) / (RS SS)) or "philips-display" (Rescale, SS ignored) */
  double philips_scale_slope; /* SS of the first file, 0 when absent */
  int has_window;          /* DICOM WindowCenter/Width of the first file */
  double window_center, window_width;
  double step;             /* slice step used (mm) */
  double step_min, step_max; /* measured steps between consecutive positions (mm) */
  int nonuniform;          /* steps outside the tolerance */
  int resampled;           /* 1 when resampled to the uniform step */
  double tilt_deg;         /* angle between the slice normal and the slice-to-slice direction */
  int tilted;              /* tilt above 0.01 degree */
  int reordered;           /* file / instance order differed from the position order */
};

void series_opts_default(struct series_opts *o);

/* The engine: as series_load_volume with options; rep (may be NULL) receives what was found. */
int series_load(const char *const *inputs, int ninputs, const struct series_opts *o, struct volume *out,
                struct series_report *rep, char *err, size_t errlen);

#endif
