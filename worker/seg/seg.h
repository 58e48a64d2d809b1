/* seg: segmentation profiles - which method runs on which part of a series, with what
 * parameters, and the mask brought back to the series' ORIGINAL grid and geometry.
 *
 *   mr-brain  three tissues (1 CSF, 2 GM, 3 WM) by four-phase LBF (lbfmp.h) inside the brain,
 *             initialised by K-means. The brain is the non-zero region when the background is
 *             exactly zero (skull-stripped series); otherwise the foreground above a noise floor
 *             (twice the background's mean after a sigma-1 smoothing, the largest connected part,
 *             holes filled). The profile does NOT strip a skull: with one present, scalp, skull
 *             and neck are segmented into the same three labels; the report then carries a
 *             warning when the foreground exceeds 2.5 litres (a brain with its CSF is 1.2-1.8).
 *   ct-bone   label 1: HU >= bone_hu (200) as the start, two-phase LBF refinement in a band of
 *             band_mm around that boundary (bone window), the marrow inside closed cortical rings
 *             filled slice by slice, components under min_component_mm3 removed.
 *   ct-organ  label 1: one organ from a seed in LPS mm: region growing with local statistics,
 *             two-phase LBF refinement on the region's box (soft-tissue window -160..240 HU), the
 *             connected part holding the seed, holes filled; then refused (TP_ESEG, the reason)
 *             when implausible as an organ: mean below -30 HU, more than half the body, or
 *             reaching the body's outline (seg.c: organ_plausible).
 *   generic   label 1: two-phase LBF from Otsu's threshold, parameters from the options.
 * A --method override runs a baseline in the profile's place (kmeans, fcm, kfcm, flicm, aco,
 * mrf, otsu, kapur, fwe, cheng, region, watershed, graphcut; lbf-const = the LBF with a constant step).
 * watershed (wshed.h) and graphcut (gcut.h) take the seed like region: ct-organ and generic only. All stages are pure; no I/O here. */
#ifndef SEG_H
#define SEG_H

#include <stddef.h>

#include "aco.h"
#include "flicm.h"
#include "lbf.h"
#include "mrf.h"
#include "organ.h"
#include "vol.h"

enum seg_profile { SEG_MR_BRAIN, SEG_CT_BONE, SEG_CT_ORGAN, SEG_GENERIC };
enum seg_method { SEG_M_DEFAULT, SEG_M_LBF, SEG_M_LBF_CONST, SEG_M_KMEANS, SEG_M_FCM, SEG_M_KFCM,
                  SEG_M_REGION, SEG_M_OTSU, SEG_M_KAPUR, SEG_M_FLICM, SEG_M_WATERSHED, SEG_M_ACO, SEG_M_FWE,
                  SEG_M_GRAPHCUT, SEG_M_MRF, SEG_M_CHENG };

/* The method families: thresholds (otsu, kapur, fwe, cheng), clusterings (kmeans, fcm, kfcm, flicm, aco,
 * mrf)
 * and seeded organ methods (region, watershed, graphcut). */
int seg_method_is_threshold(enum seg_method m);
int seg_method_is_cluster(enum seg_method m);
int seg_method_is_seeded(enum seg_method m);

struct seg_opts {
  enum seg_profile profile;
  enum seg_method method;
  int has_seed;
  double seed_lps[3];          /* ct-organ (and region, watershed): seed in patient LPS mm */
  struct lbf_params lbf;       /* LBF parameters (the profile adjusts what it must) */
  double bone_hu;              /* ct-bone threshold start; default 200 */
  double band_mm;              /* ct-bone refinement band half width; default 3 */
  double min_component_mm3;    /* ct-bone: smaller components removed; default 100 */
  double rg_k, rg_tol;         /* ct-organ region growing: k sd and the floor (HU); rgrow.h */
  double rg_radius_mm;         /* its local-mean box half-width */
  int open_layers;             /* ct-organ: opening that cuts leaks, in voxel layers; default 2 */
  unsigned long random_seed;   /* aco's random choices (--random-seed); default 1 */
};

struct seg_report {
  const char *profile, *method; /* static names */
  int crop_lo[3], crop_hi[3];  /* processed box, voxels [lo, hi) of the original grid */
  long long domain_voxels;
  struct lbf_stats lbf;        /* when an LBF ran */
  int lbf_ran;
  double init_seconds, total_seconds;
  int seed_voxel[3];
  double seed_moved_mm;         /* ct-organ: how far a failed seed was moved for its one retry (0: none) */
  char seed_retry[96];         /* why it was moved (empty: no retry) */
  double thresholds[2];
  double fuzzy_abc[3];         /* fwe, cheng: the membership parameters a < b < c (thr.h); 0 0 0 otherwise */
  int nclusters;
  double centres[8];
  int aco_ran, mrf_ran, flicm_ran; /* which clustering ran (mrf: --method mrf, or mr-brain's LBF start) */
  struct aco_result aco;       /* its figures: the colony's iterations, groups, the walk's ants */
  struct mrf_result mrf;       /* EM iterations, sweeps, convergence, the bias field */
  const char *lbf_start;       /* mr-brain's LBF: the start's method ("kmeans" or "mrf"; NULL: no LBF) */
  double start_noise_sd;       /* its rule (seg.c, profile_mr_brain): the image's noise s.d., */
  double start_separation;     /* the closest K-means centres' distance over it, */
  double start_noise_error;    /* and the error noise alone makes between them, Phi(-d/2) */
  struct flicm_result flicm;
  long long label_voxels[4];   /* voxels per label 0..3 in the output */
  int components_removed;
  int organ_ran;               /* ct-organ: its stages' figures (leak cut, anchor, radii) */
  struct organ_stats organ;
  double organ_mean;           /* ct-organ's plausibility check: the mask's mean value (HU), */
  double organ_body_fraction;  /* its share of the body's voxels, */
  long long organ_skin_voxels; /* its voxels near the body's outline (seg.c: organ_plausible) */
  char warning[160];
};

void seg_opts_default(struct seg_opts *o);
/* Name <-> value; the parse functions return 0 or TP_EPROFILE. */
int seg_parse_profile(const char *s, enum seg_profile *out);
int seg_parse_method(const char *s, enum seg_method *out);
const char *seg_profile_name(enum seg_profile p);
const char *seg_method_name(enum seg_method m);

/* Runs profile o->profile on img (3-D; borrowed). *out gets img's dims and geometry (the
 * original grid) with the profile's labels (caller frees: mask_free); rep may be NULL.
 * Returns 0 or TP_EINVAL, TP_ENOMEM, TP_ESEED, TP_EEMPTY, TP_EPROFILE, TP_ESEG; err says why. */
int seg_run(const struct volume *img, const struct seg_opts *o, struct mask *out,
            struct seg_report *rep, char *err, size_t errlen);

/* Connected components (6-neighbour) of the non-zero voxels of m: removes those with fewer than
 * min_voxels voxels; returns how many were removed (or TP_ENOMEM). */
int seg_remove_small(struct mask *m, size_t min_voxels);
/* Keeps only the component holding voxel index v (or the largest one when v is not in m).
 * Returns 0 or TP_ENOMEM / TP_EEMPTY. */
int seg_keep_component(struct mask *m, size_t v);
/* Fills the zero regions not connected to the grid's border (6-neighbour), the border being the
 * faces of the axes longer than one voxel (so a single slice's holes are filled). */
int seg_fill_holes(struct mask *m);

#endif
