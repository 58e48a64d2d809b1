/* lbf: the local binary fitting / region-scalable fitting level set (Li et al. 2008; the source
 * paper's eqs. 17-23), with the paper's variable time step (eq. 24) or a constant step.
 *
 * The engine evolves one or two level-set functions over a 3-D grid restricted to a domain:
 *   one  function  -> two phases, M1 = H(phi), M2 = 1 - H(phi)          (lbf_segment, this file)
 *   two  functions -> four phases, M = H1 H2, (1-H1) H2, H1 (1-H2), (1-H1)(1-H2)   (lbfmp.h)
 * Per iteration (eq. 23): the local fits f_p = K*(M_p I) / K*M_p, the fitting errors
 *   e_p(x) = int_domain K(y - x) |I(x) - f_p(y)|^2 dy = I^2 K*1 - 2 I K*f_p + K*f_p^2,
 * then for every level set j
 *   dphi_j/dt = -delta(phi_j) sum_p lambda_p e_p dM_p/dH_j + nu delta(phi_j) kappa_j
 *               + mu (lap phi_j - kappa_j),   kappa = div(grad phi / |grad phi|),
 * explicit in time with step tau(x) = tau0 g(x), g = 1 / (0.5 + |grad(K*I)|) + 1 (eq. 24, on
 * intensities scaled to [0, 255]) or tau(x) = tau0.
 *
 * Lengths: with spacing (mr-brain) phi, eps, band and the derivatives are in units of the finest
 * axis's spacing, h_a = spacing_a / finest (1 on a cubic grid), so a surface and its curvature are
 * the same whatever the slice thickness; without it (the CT profiles) every axis counts as 1.
 *
 * Stability bound (enforced): linearised at |grad phi| = 1, the second-order part
 * mu lap phi + (nu delta - mu) kappa is a diffusion whose coefficients are at most
 * mu + nu delta_max along each axis, and an explicit step of a diffusion with coefficient c on
 * steps h_a is stable when tau 2 c sum_a 1/h_a^2 <= 1, so
 *   tau_max * 2 (sum_a 1/h_a^2) (mu + nu delta_max) <= 1, i.e. tau_max * 2 d (mu + nu delta_max)
 *   <= 1 on a cubic grid (d = 3)                 (Li et al. 2005 state mu tau < 1/4 for d = 2),
 * with tau_max = 3 tau0 for the variable step (g <= 3) and tau0 for the constant one; a larger
 * tau0 is lowered to the bound and the stats say so. The data term is of order zero (no
 * derivatives) and does not enter the bound; phi is clamped to [-band, band], so no step can run
 * away.
 *
 * Heaviside and delta: the compactly supported pair of Li et al. 2010 (DRLSE),
 *   H(x) = (1 + x/eps + sin(pi x/eps)/pi) / 2 on |x| <= eps (0 below, 1 above),
 *   delta(x) = (1 + cos(pi x/eps)) / (2 eps) on |x| <= eps, 0 outside; delta_max = 1/eps.
 * Compact support makes the narrow band exact: a voxel whose phi sits at the clamp +-band with
 * no neighbour inside the band has delta = 0 and zero derivatives, so it cannot change, and is
 * skipped.
 *
 * Fits where a phase is absent: K*M_p vanishes there and the local mean is undefined; the fit is
 * regularised as f_p = (K*(M_p I) + w m_p) / (K*M_p + w) with m_p the phase's global mean and
 * w = fit_prior (small), i.e. the minimiser of the local fitting energy plus w times a weak
 * global one. A phase with no voxels at all gets m_p far above the image range (it stays empty).
 *
 * Speed: the grid is what the caller passes (crop to the region of interest first); fits can be
 * computed on a grid coarser by 2 along axes where sigma >= 2 voxels (box average down, Gaussian
 * with the variance reduced by the box and the interpolation, trilinear back up at band voxels
 * only); Gaussian passes are fused over all fields of an iteration and run on all cores. The
 * step is narrow-band and in place (no second phi buffer): only x chunks of rows off the clamp
 * are visited; the two-phase box sums are updated only where H changed; with fit_shrink 0 the
 * last phase's smoothed fields follow by linearity (K*M_last = K*1_dom - sum K*M_p). None of
 * this changes the scheme: the masks are the same as those of the plain dense iteration.
 *
 * Length weight in the noise's units (nu_noise > 0): the data term lambda e_p is, up to the factor
 * lambda 2 s^2, the negative log-likelihood of Gaussian noise of s.d. s around the local fit
 * (the LGDF reading of the fitting energy with one pooled variance), so a fixed nu weighs the
 * length against the data more weakly the noisier the image; nu = nu_noise lambda 2 s^2 keeps
 * the ratio of the length to the log-likelihood, i.e. the prior's strength, the same at any
 * noise level (as a Potts weight beta does in an MRF). s is estimated from the image: 1.4826 x
 * the median |I - mean of the 4 in-plane neighbours| / sqrt(5/4) over the domain. nu enters the
 * stability bound, so a noisier image gets a smaller time step.
 *
 * Convergence (the same for both step rules): stop when every tested phase (the object {phi > 0}
 * of the two-phase engine over the whole grid, i.e. with the start outside the domain, which is
 * what the profiles paste; the three tissues of lbfmp inside it) overlaps itself of conv_window iterations
 * before with Dice >= 1 - conv_tol, i.e. its voxels that changed phase over the window (either
 * way, counted once however often they flipped) are at most conv_tol of its volume then and now
 * together; else at max_iter, and then converged is 0. The change is measured against the
 * object, not the domain (a band or crop around a small organ is several times its volume), and
 * as an overlap, not a net volume (a front that takes voxels on one side and gives them back on
 * the other changes the volume little and the mask a lot). Deterministic: the same input gives
 * the same phi whatever the thread count. */
#ifndef LBF_H
#define LBF_H

#include <stddef.h>
#include <stdint.h>

#include "vol.h"

struct lbf_params {
  double sigma_mm;      /* K_sigma's standard deviation in mm (eq. 19); per axis / spacing */
  double lambda1;       /* weight of the inside fit e1 (two-phase) */
  double lambda2;       /* weight of the outside fit e2 (two-phase) */
  double nu;            /* length weight nu (eq. 22), in (0..255 intensity)^2 units */
  double nu_noise;      /* > 0: nu in the noise's units instead, nu = nu_noise lambda 2 s^2 with s
                           the noise s.d. estimated on the domain (see below); 0: nu as given */
  double mu;            /* distance-regularisation weight mu (eq. 21) */
  double tau0;          /* time step (constant) or its base (variable, eq. 24) */
  double eps;           /* Heaviside / delta half width */
  int variable_step;    /* 1: tau = tau0 g(x) (eq. 24); 0: tau = tau0 */
  int max_iter;         /* iteration cap */
  int conv_window;      /* k of the convergence rule */
  double conv_tol;      /* converged when every tested phase's Dice with itself k iterations
                           before is >= 1 - conv_tol */
  double band;          /* phi clamped to [-band, band]; must be > eps */
  double fit_prior;     /* w of the regularised fits */
  double fit_shrink;    /* s >= 0: the fits weigh a phase "inside phi_j" by H(phi_j - s) and
                           "outside" by 1 - H(phi_j + s), i.e. from the phases' interiors one layer
                           in from the front (s = 0: exactly eq. 23's f_p; see lbf.c) */
  int coarse_fit;       /* 1: fits on the half-resolution grid where sigma allows */
  int spacing;          /* 1: the voxel spacing is honoured (lengths in the finest axis's units:
                           derivatives, eq. 24's gradient, the start's distances, the bound);
                           0: every axis counts as one unit (lbf_params_default) */
  double lo, hi;        /* intensity range mapped to [0, 255]; lo == hi: the domain's 1st..99th
                           percentiles */
  int nthreads;         /* <= 0: tpool_default_threads() */
  int img_scratch;      /* 1: img->data is the caller's scratch copy and may be overwritten with the
                           [0, 255] intensities (one field less); 0: img is left as it is */
  void (*progress)(void *ctx, double fraction); /* optional: after each iteration, with
                           iterations / max_iter (the convergence rule may stop it sooner) */
  void *progress_ctx;   /* borrowed, passed to progress */
};

/* nu_noise of the mr-brain profile: nu = 0.4 lambda 2 s^2 (lbf_params_default keeps nu_noise 0,
 * the fixed nu, for the other profiles) */
#define LBF_NU_NOISE 0.4

#define LBF_HIST 512

struct lbf_stats {
  int iterations;       /* iterations run */
  int converged;        /* 1 if the convergence rule stopped it (0: max_iter) */
  double tau0;          /* tau0 actually used (after the stability bound) */
  int tau_lowered;      /* 1 if tau0 was lowered to the bound */
  long long last_changes; /* sign changes in the last window */
  long long last_volume_change; /* the largest net volume change of a {phi_j > 0} over the last window */
  double window_dice;   /* the lowest Dice of a tested phase with itself conv_window iterations
                           before, at the last iteration (1 before the window is full) */
  double seconds;       /* wall time of the evolution */
  double noise_sd;      /* with nu_noise: the estimated noise s.d. on the [0, 255] scale (else 0) */
  double nu;            /* the length weight used */
  long long band_voxels;  /* voxels updated in the last iteration */
  double t_box, t_fit, t_step; /* seconds in stages 1, 2+3, 4 (summed over iterations) */
  long long changes[LBF_HIST]; /* sign changes of each of the first LBF_HIST iterations */
};

/* Li's defaults adapted to 3-D (see lbf.c for the reasoning): sigma 3 mm, lambda 1/1 scaled by
 * 0.002, nu 0.001 * 255^2 * 0.002, mu 1, eps 1.5, tau0 0 = the bound (tau0 = bound/3 for the
 * variable step), band 3, fits on the coarse grid, fit_shrink 0 (eq. 23 exactly), conv_tol 2e-3
 * (Dice 0.998) over conv_window 10, max_iter 300, nu_noise 0 (the fixed nu; mr-brain sets
 * LBF_NU_NOISE). */
void lbf_params_default(struct lbf_params *p);

/* The largest stable tau0 for p in ndim dimensions on a cubic grid (the bound above;
 * variable_step divides by 3). */
double lbf_tau_bound(const struct lbf_params *p, int ndim);

/* The same bound on a 3-D grid of steps h[0..2] (in the units of phi; lbf_grid_steps). */
double lbf_tau_bound_h(const struct lbf_params *p, const double h[3]);

/* The steps h[0..2] the engine uses for img: with p->spacing, each axis's spacing over the
 * finest one (axes within 0.1 % of the finest count as 1 exactly, so a cubic grid gives 1, 1, 1
 * and the unit-spacing arithmetic); without it 1, 1, 1. */
void lbf_grid_steps(const struct volume *img, const struct lbf_params *p, double h[3]);

/* The noise s.d. of img (borrowed) inside dom (NULL = all; non-zero = in), in img's units: 1.4826
 * x the median |I - mean of the 4 in-plane neighbours| / sqrt(5/4), over the domain voxels whose
 * 4 neighbours are in it (the median ignores the residuals at tissue fronts); the estimate that
 * nu_noise uses. 0 when no voxel qualifies. */
double lbf_noise_sd(const struct volume *img, const uint8_t *dom);

/* Heaviside and delta of the scheme (exposed for tests). */
double lbf_heaviside(double x, double eps);
double lbf_delta(double x, double eps);

/* Two-phase segmentation of img (3-D) inside domain (borrowed; NULL = every voxel), starting from
 * init (borrowed; non-zero = inside, phi > 0). domain and init must have img's dims. *out gets
 * img's dims and geometry, label 1 where phi > 0 inside the domain (caller frees: mask_free).
 * st may be NULL. Returns 0, TP_EINVAL, TP_ENOMEM or TP_EEMPTY (empty domain). */
int lbf_segment(const struct volume *img, const struct mask *domain, const struct mask *init,
                const struct lbf_params *p, struct mask *out, struct lbf_stats *st, char *err,
                size_t errlen);

/* conv_phases of lbf__evolve: phase p's Dice is tested by the convergence rule; with
 * LBF_CONV_GRID(p) its volume counts the voxels outside the domain too (they keep their start) */
#define LBF_CONV_PHASE(p) (1u << (p))
#define LBF_CONV_GRID_SHIFT 4
#define LBF_CONV_GRID(p) (1u << (LBF_CONV_GRID_SHIFT + (p)))

/* The engine, shared with lbfmp.c. phi[0..nls-1] (grid of img, nls 1 or 2) are evolved in place;
 * lambda[p] weighs phase p (p's bit j set = outside phi_j); a phase with no voxels gets a far
 * mean (it stays empty). conv_phases: the phases the convergence rule tests (LBF_CONV_PHASE,
 * LBF_CONV_GRID). dom may be NULL. img has fewer than 2^31 voxels. */
int lbf__evolve(const struct volume *img, const uint8_t *dom, int nls, float *const *phi,
                const double *lambda, unsigned conv_phases, const struct lbf_params *p,
                struct lbf_stats *st, char *err, size_t errlen);

/* malloc (zero: calloc) for the engine's fields; large ones 2 MB aligned with transparent huge
 * pages requested. Freed with free(). */
void *lbf__alloc(size_t n, int zero);

/* Initial phi from a binary region (inside = nonzero): a clamped city-block distance with steps
 * h (NULL: 1, 1, 1), the distance to the face between the two sides: +-h_a / 2 at a voxel whose
 * neighbour along a is across (the smallest such a), plus h_b per step along b further away, at
 * most +-band; on a cubic grid +-0.5, +-(n + 0.5) n layers away. */
void lbf__init_phi(const uint8_t *inside, const int dim[3], const double h[3], double band,
                   int nthreads, float *phi);

#endif
