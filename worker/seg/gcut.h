/* gcut: seeded binary graph cut (the source paper's Fig. 3): n-links between neighbouring voxels,
 * t-links to the source (the organ, from the seed) and the sink (the background), the minimum cut
 * by the Boykov-Kolmogorov max-flow algorithm over a 6- or 26-neighbourhood in 3-D.
 *
 * The energy (Boykov and Jolly 2001; Boykov and Kolmogorov 2004, IEEE PAMI 26(9), eq. 1):
 * E(L) = lambda sum_p D_p(L_p) + sum_{p,q neighbours, L_p != L_q} B_pq, on I = the image clamped
 * to [lo, hi] (when lo < hi) and smoothed by a Gaussian of sigma_mm, with
 *   B_pq = exp(-(I_p - I_q)^2 / (2 sigma^2)) / dist(p, q), sigma = the s.d. of I in the seed ball,
 *     dist in units of the smallest voxel spacing;
 *   D_p: GCUT_BAND (default): D_p(organ) - D_p(background) = -1 inside the organ's band
 *     |I_p - mean| <= max(band_k sd, min_tol), +1 outside; after the first cut (local_mm > 0)
 *     the band is about the organ's local mean m(p), the last cut's source side averaged with a
 *     Gaussian of local_mm about p, its sd that of the residuals I - m over the side (a liver has
 *     perfusion territories 30 HU apart: the one mean's band, 2.5 x 20 HU, holds the muscle
 *     and the diaphragm beside it); or GCUT_LIKELIHOOD: -ln of the organ's Gaussian (mean, sd)
 *     against -ln of the histogram of the graph's voxels outside the organ;
 *   hard constraints: the watershed's markers (mark.h): the organ seeds, a ball of
 *     seed_radius_mm around the seed, tied to the source; the background seeds, the grid's four
 *     in-plane faces and the voxels whose value lies farther than max(k sd0, min_tol) from the
 *     ball's mean (sd0 = the s.d. of the ball's unsmoothed values), tied to the sink;
 *   the star-shape prior (Veksler 2008, when star): an infinite arc from each voxel to its
 *     neighbour on the line towards its centre, so the organ is star-shaped about it; without
 *     it the cut follows same-HU tissue from organ to organ (the shared CT's liver took the
 *     spleen). GCUT_STAR_LINE: the seed the one centre. GCUT_STAR_MULTI: those cuts, then
 *     centres taken inside the last one (the seed, then farthest-point sampling of its voxels
 *     at least centre_depth_mm deep, while one lies centre_gap_mm from all taken, at most
 *     centres_max) and each voxel's line to its nearest centre (Gulshan et al. 2010's star
 *     about several centres), iters cuts more: the centres lie in the seed's cut, so their
 *     stars reach the organ's concavities the seed's lines cross out of it.
 * The organ's mean and sd start from the ball (sd = sd0 when raw_sd) and are re-estimated from the
 * cut's source side, the background's histogram from its sink side, for up to iters cuts (per
 * stage). The graph holds only the voxels connected (in the chosen neighbourhood) to the organ seeds
 * through voxels that are not background seeds, in their bounding box: every other voxel is
 * either a background seed or cut off from the organ by them, so its label is fixed and the cut
 * there is independent (an n-link to a background seed becomes a t-link to the sink of the same
 * weight). Weights are integers (x GCUT_SCALE, rounded): the flow is exact and the cut does not
 * depend on summation order. Deterministic. */
#ifndef GCUT_H
#define GCUT_H

#include <stddef.h>
#include <stdint.h>

#include "vol.h"

#define GCUT_SCALE 1000 /* capacity units per unit of energy */

/* the shape prior about the seed */
enum gcut_star {
  GCUT_STAR_NONE = 0,
  GCUT_STAR_LINE = 1,  /* star-shaped about the seed along straight lines (Veksler 2008) */
  GCUT_STAR_MULTI = 2, /* GCUT_STAR_LINE's cuts, then a star about several centres taken inside
                        * that cut (Gulshan et al. 2010), each voxel's line to its nearest one */
};
#define GCUT_CENTRES_MAX 32

/* the regional term D_p */
enum gcut_model {
  GCUT_BAND,       /* D_p(organ) - D_p(background) = -1 when |I_p - mean| <= max(band_k sd, min_tol), else +1 */
  GCUT_LIKELIHOOD, /* -ln Pr(I_p | organ Gaussian) + ln Pr(I_p | background histogram) */
};

struct gcut_params {
  double lo, hi;          /* intensity window (lo < hi) applied first; default 0, 0 = none */
  int nthreads;           /* threads of the stages that have them (the smoothing); 0 = default */
  int nbh;                /* n-links: 6 or 26 neighbours; default 6 */
  double lambda;          /* weight of the regional term D against the boundary term B; default 1 */
  double seed_radius_mm;  /* organ seeds: ball around the seed; default 3 */
  double k, min_tol;      /* background seeds: |I - seed mean| > max(k sd, min_tol); 5, 10 */
  double sigma_mm;        /* smoothing before everything (0 = none); default 1 */
  int star;               /* the star-shape prior (enum gcut_star); default GCUT_STAR_MULTI */
  int centres_max;        /* GCUT_STAR_MULTI: centres at most, the seed's included (1..
                           * GCUT_CENTRES_MAX); default 16 */
  double centre_gap_mm;   /* ... each at least this far from the others (> 0); default 12 */
  double centre_depth_mm; /* ... and this deep inside the seed's cut (>= 0); default 5 */
  int iters;              /* cuts at most per stage, the models re-estimated between (>= 1); default 2 */
  enum gcut_model model;  /* default GCUT_BAND */
  double band_k;          /* GCUT_BAND's half-width in organ s.d.; default 2.5 */
  double local_mm;        /* GCUT_BAND after the first cut: the band about the organ's local mean
                           * (Gaussian of local_mm over the last cut's organ); 0 = the one mean;
                           * default 10 */
  int raw_sd;             /* 1: the organ's s.d. starts at, and stays above, the ball's unsmoothed
                           * s.d.; 0: starts at the smoothed s.d., re-estimated freely; default 1 */
};

void gcut_params_default(struct gcut_params *p);

struct gcut_stats {
  double flow;                        /* the maximum flow = the cut's cost, energy units */
  long long source_seeds, sink_seeds; /* voxels tied to the source / the sink */
  long long nodes;                    /* voxels of the graph (free voxels and organ seeds) */
  int box_lo[3], box_hi[3];           /* the graph's box in the grid, inclusive */
  double seed_mean, seed_sd;          /* of the ball's values (unsmoothed) */
  double organ_mean, organ_sd;        /* the organ model of the last cut */
  int iterations;                     /* cuts made (both stages of GCUT_STAR_MULTI) */
  int centres;                        /* star centres of the last cut (1: the seed) */
  long long augmentations;            /* augmenting paths */
  size_t graph_bytes;                 /* the max-flow's arrays */
  double seconds_build, seconds_flow;
};

/* Segments the organ holding voxel seed (i, j, k) of img (borrowed). *out gets img's dims and
 * geometry, label 1 for the organ (caller frees: mask_free); st may be NULL. Returns 0, TP_ESEED
 * (seed outside the grid), TP_EINVAL, TP_ENOMEM, TP_EEMPTY; err says why. */
int gcut_segment(const struct volume *img, const int seed[3], const struct gcut_params *p,
                 struct mask *out, struct gcut_stats *st, char *err, size_t errlen);

/* ---- the max-flow stage on its own (gcut_segment's; exposed for tests) ---- */

/* Direction k (0 .. nbh-1) of the neighbourhood nbh (6 or 26) as (dx, dy, dz) into d; the
 * reverse of direction k is nbh - 1 - k. */
void gcut_dir(int nbh, int k, int d[3]);

/* A directed graph on a grid of nodes (x fastest): arcs from each node to its nbh neighbours,
 * t-links from the source and to the sink. Voxels on the grid's faces are no nodes: no t-link,
 * no arc in or out (the search reads a node's neighbours without bounds checks). All arrays
 * borrowed; cap, cs and ct are left holding the residual capacities. */
struct gcut_graph {
  int dim[3];
  int nbh;      /* 6 or 26 */
  int32_t *cap; /* dim product x nbh: cap[v * nbh + k] = capacity of the arc v -> v + d_k, >= 0 */
  int32_t *cs;  /* capacity source -> v, >= 0 */
  int32_t *ct;  /* capacity v -> sink, >= 0 */
};

struct gcut_flow_stats {
  long long augmentations;
  size_t bytes; /* the search's own arrays */
};

/* Maximum flow from source to sink by the Boykov-Kolmogorov algorithm (growth of the search trees
 * S and T, augmentation, adoption of orphans; BK 2004, section 3). *flow gets the maximum flow;
 * side (dim product bytes) gets 1 for the nodes of the source side of a minimum cut (those still
 * reachable from the source in the residual graph: the tree S at the end), 0 elsewhere. fs may be
 * NULL. Returns 0, TP_EINVAL (bad neighbourhood, negative capacity, a node on a face), TP_ENOMEM. */
int gcut_maxflow(struct gcut_graph *g, uint8_t *side, long long *flow, struct gcut_flow_stats *fs,
                 char *err, size_t errlen);

#endif
