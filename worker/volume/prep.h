/* prep: the source paper's preprocessing, each stage a pure function over struct volume (no I/O).
 * Stages apply to every stack of a 4-D volume independently. Order in prep_run (the paper's):
 *   HU (eq. 1: Rescale Slope/Intercept, already applied by series.c)
 *   -> window level/width (eq. 2) -> trilinear inter-slice interpolation (eq. 15)
 *   -> 1-D median along z -> 2-D weighted neighbourhood mean in-plane (eq. 16)
 *   -> histogram equalization.
 * SNR (eq. 25) is measured just before and just after the two filters (Table 9 compares them). */
#ifndef PREP_H
#define PREP_H

#include <stddef.h>

#include "vol.h"

/* Eq. 2, exactly: g = 0 for x <= L - W/2, 255 for x > L + W/2, 255 (x - (L - W/2)) / W between.
 * In place. W must be > 0 (else TP_EINVAL). */
int prep_window(struct volume *v, double level, double width);

/* Eq. 15: trilinear interpolation to an isotropic grid of spacing mm (> 0) covering the same
 * extent from voxel 0 (each axis: n' = floor((n-1) sp / mm) + 1 samples). The geometry matrix is
 * rescaled column by column, so patient positions of the samples are exact. An axis whose spacing
 * already equals mm is copied unchanged. out is allocated (caller frees); v is untouched. */
int prep_resample(const struct volume *v, double mm, struct volume *out);
/* The spacing "iso" means: the smallest in-plane spacing. */
double prep_iso_spacing(const struct volume *v);

/* 1-D median along k of odd length n (>= 1); at the ends the window is cut to the slices that
 * exist (the median of fewer values). In place; TP_EINVAL for even or non-positive n. */
int prep_zmedian(struct volume *v, int n);

/* Eq. 16: g(i,j) = sum_w w(a,b) f(i+a, j+b) / sum_w w(a,b) in-plane, 3x3 or 5x5 window with binomial
 * weights (1 2 1 and 1 4 6 4 1, outer products), normalised over the neighbours inside the image.
 * In place; size must be 3 or 5. */
int prep_mean(struct volume *v, int size);
/* The normalised weights (size*size values summing to 1) prep_mean uses for an interior voxel. */
void prep_mean_weights(int size, double *w);

/* Histogram equalization to 0..255: out = 255 (C(x) - C(min)) / (N - C(min)), C the cumulative
 * histogram over 4096 equal bins spanning [min, max] of each stack. Monotone non-decreasing in x.
 * A constant stack becomes 0. In place. */
int prep_equalize(struct volume *v);

/* SNR (eq. 25), in dB, over the first stack: 10 log10(mean^2 / variance). The paper's Table 9
 * reports an SNR before and after filtering; its eq. 25 was not available to us in full, so this is
 * the standard no-reference definition (signal = mean intensity, noise = standard deviation),
 * stated here and in docs/algorithms.md. Returns +INFINITY for a constant non-zero volume, NAN if
 * empty. */
double prep_snr(const struct volume *v);
#define PREP_SNR_DEFINITION "10*log10(mean^2/variance) over the volume (no-reference; see docs/algorithms.md, SNR (eq. 25))"

struct prep_opts {
  int window;          /* apply eq. 2 with level/width */
  double level, width;
  double spacing;      /* 0: none, > 0: mm, < 0: iso (prep_iso_spacing) */
  int zmedian;         /* 0: none, else odd length */
  int mean;            /* 0, 3 or 5 */
  int equalize;        /* histogram equalization */
  int snr;             /* measure eq. 25 before/after the filters into prep_log (costs two passes) */
};

struct prep_log {
  double spacing;      /* spacing used for the resampling (mm) */
  double snr_before;   /* eq. 25 before the filters (median, mean); NAN unless opts.snr */
  double snr_after;    /* eq. 25 after them; NAN unless opts.snr */
};

void prep_opts_default(struct prep_opts *o);
/* Runs the enabled stages in order on *v (replaced when resampled). Returns 0 or TP_E*. */
int prep_run(struct volume *v, const struct prep_opts *o, struct prep_log *log, char *err, size_t errlen);

#endif
