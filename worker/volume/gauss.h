/* gauss: separable Gaussian smoothing of 3-D float fields, the kernel K_sigma of the LBF energy
 * (eq. 19) and of the variable step's edge indicator (eq. 24).
 *
 * The kernel is sampled, truncated at `radius` voxels and normalised to sum exactly 1 along each
 * axis. Outside the grid the fields are taken as zero: K * X is then the integral of X over the
 * grid, which is what the LBF ratios K*(M I) / K*M need (the domain integral of eq. 19), and a
 * caller who wants a normalised average divides by K * 1 itself. Several fields of one grid are
 * smoothed in one call ("fused": one thread start-up, one pass of the line buffers per axis for
 * all of them), and the work is split over threads by slabs (tpool.h). The result is
 * bit-identical whatever the number of threads: every output value is one fixed sum. */
#ifndef GAUSS_H
#define GAUSS_H

#include <stddef.h>

#define GAUSS_MAX_RADIUS 64

struct gauss_kernel {
  int radius;                        /* taps -radius..radius */
  float w[GAUSS_MAX_RADIUS + 1];     /* w[t] = weight of offset +-t; w[0] + 2 sum w[t>0] = 1 */
};

/* Kernel of standard deviation sigma (in voxels) truncated at ceil(truncate * sigma) voxels
 * (truncate 2 is Li's choice, 3 the usual one). sigma <= 0 gives the identity (radius 0).
 * Returns 0 or TP_EINVAL (radius above GAUSS_MAX_RADIUS, non-finite sigma). */
int gauss_kernel_make(double sigma, double truncate, struct gauss_kernel *out);

/* Smooths nf fields of dim[0]*dim[1]*dim[2] floats in place along each axis a with kernel k[a]
 * (borrowed; a radius-0 kernel skips that axis). nthreads <= 0 means tpool_default_threads().
 * Returns 0 or TP_ENOMEM / TP_EINVAL. */
int gauss_smooth(float *const *fields, int nf, const int dim[3], const struct gauss_kernel k[3],
                 int nthreads);

/* The same on the sub-box [lo, hi) of the grid only, as if the grid were that box (zero outside
 * it); values outside the box are left as they are. An output whose taps all fall inside the box
 * (at least radius voxels from its faces, or at a face of the grid) equals gauss_smooth's bit
 * for bit. Returns 0 or TP_ENOMEM / TP_EINVAL. */
int gauss_smooth_box(float *const *fields, int nf, const int dim[3], const int lo[3],
                     const int hi[3], const struct gauss_kernel k[3], int nthreads);

#endif
