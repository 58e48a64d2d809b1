/* organ: one abdominal organ from one seed voxel in a CT (the ct-organ profile's pipeline; seg.c
 * calls it). A pure stage over struct volume -> struct mask: no I/O.
 *
 * Stages:
 *  1. Seeded region growing with local statistics (rgrow.h): the voxels connected to the seed
 *     whose local mean lies within the region's mean +- max(k sd, tol), then stage 2. When the
 *     scan of stage 2 cut no leak and its smallest opening lost less than leak_drop of the
 *     region (on a coarse grid the scan may hold that one radius only; the region stopped at the organ's edge, or at a slow drift of
 *     the organ's density: a seed in one of a liver's two perfusion territories grows that one
 *     only), the growing is run again with the adaptive trend (rg.adapt_radius_mm, default 10)
 *     and stage 2 again; that region replaces the first when its scan cut no leak either, its
 *     mean is within the first region's band and not below min_mean (a trend that drifted out
 *     of the organ reaches its neighbours through necks, or the fat, which has none). When
 *     stage 2 did cut a leak (or its smallest opening lost leak_drop or more), the adaptive
 *     growing runs all the same, from a seed that survived the cut, inside everything but what
 *     the cut took off (the grown region minus the opened one: the neighbour reached through the
 *     neck), with the same test for keeping it and one more (the trend grew no larger than the
 *     first growth, the organ with its leak: else it found a way out of its own): the trend
 *     cannot follow that neck again, and it can still follow the organ's own drift (the spleen's
 *     brighter upper part, the liver's second territory) that the one mean had stopped at.
 *     Without the exclusion the trend runs down the leak (86 % of the body from a spleen seed).
 *     What the cut took off holds the organ's own tissue too, where the one mean's band took it
 *     only in part (a seed in the liver's darker territory: the brighter one, at the band's edge,
 *     is taken as a lattice of voxels that the smallest opening erases); excluded, that lattice
 *     riddles the trend's region with holes, and the region's own scan then loses a leak's share
 *     and refuses it (liver Dice 0.61-0.71 at 2.5-3.5 mm). So the cut-off voxels inside the
 *     closing of the trend's region by a ball of the cut's radius (its gaps and bays narrower
 *     than the necks the cut found) are added to it before its scan (given_back); the neighbour
 *     beyond a neck lies outside that closing. Such a territory, riddled with holes where the
 *     one mean's band ended, may also be thick and still erode like a thin part: it falls off in
 *     the scan at a radius above the leak's neck, and the scan's largest cut takes it with the
 *     leak. The trend's region meets it along the organ's own cross-section, a neighbour beyond
 *     a neck only across the neck: the thick parts of what the cut took off (the opening's other
 *     cores at the cut's radius r, dilated by r back inside the first growth) whose faces against
 *     the trend's region exceed the ball's cross-section pi r^2 are readmitted to the domain and
 *     the trend grown again (readmitted); that region is kept when it grew by no more than the
 *     voxels readmitted (the organ's own part is filled, a way out of the organ grows beyond it)
 *     and passes the same tests, else the one grown outside all of the cut-off part is judged.
 *     When that trend is refused too, stages 1-2 run once more with the first statistics from a
 *     ball of rg.adapt_radius_mm about the seed, not rg.seed_radius_mm (a 5 mm ball samples one
 *     spot: in a bright stripe of an unevenly enhancing spleen its band takes the organ as a
 *     lattice that the smallest opening erases like a leak), kept when its trend is kept and that
 *     trend's mean lies inside the seed ball's band too. Else
 *     the first region's cut is not kept as it is: it holds every
 *     neighbour the one mean's band reached across a broad contact (no neck to cut: the
 *     diaphragm's and the abdominal wall's muscle along a liver's dome), and the trend grown
 *     inside it, which cannot walk out of it, stops where the organ meets such a neighbour; it
 *     starts from the anchor's ball (stage 2), not the seed's, whose statistics are the ones whose
 *     band reached the neighbours (a seed in a spot of the organ at the neighbour's density keeps
 *     the neighbour), and that region (not cut again: it lies inside an opened region) is kept
 *     when it holds the seed and passes the same tests, else the one grown from the seed's ball
 *     is judged so (trend_inside).
 *     Every trend's region is kept only when its growth had stopped: its last pass (of at most
 *     rg.max_passes) added no more than leak_drop of the region. The band about the trend comes
 *     from the residuals of the last pass's region; a trend walking out of the organ takes in rim
 *     voxels whose residuals (the contrast with the neighbour, averaged over a box up to 12 mm wide
 *     on a 2.5-4 mm grid) widen the band pass by pass, and it is still growing fast at the cap.
 *  2. Leak cut by a scale scan of openings (the "explosion control" of region growing used for
 *     airway trees, turned around). An organ and a neighbour of the same density (spleen and
 *     stomach wall, liver and a vessel) are joined through necks much thinner than either; the
 *     opening by a ball of radius r (erosion = the voxels whose Euclidean distance to the
 *     outside exceeds r, the part of that core holding the seed, dilation by r back inside the
 *     region, the part holding the anchor) drops what hangs on a neck thinner than about 2r.
 *     The anchor is the seed moved up the region's distance map (to the deepest of its 26
 *     neighbours while that is deeper), so that a seed clicked near the organ's surface still
 *     anchors the openings in the organ's thick part. For
 *     r = r_min, r_min + step, ... up to min(open_max_mm, open_depth_frac * the anchor's depth)
 *     the opened volume V(r) is measured; a step where V falls by at least leak_drop of V (a
 *     sudden loss of a large piece: a neck was cut) marks a leak. The result is the opening at
 *     the largest r where that happened, or at r_min when it never did (small bumps and the
 *     organ's own thin tips only erode V gradually; a sudden large loss is a separate structure).
 *  3. Refinement: the two-phase LBF level set (lbf.h, eqs. 17-23) in a band of band_mm on either
 *     side of the organ's outline (the opened region with the holes of its k slices filled; the
 *     fits see both sides), on the soft-tissue window [win_lo, win_hi] HU; the holes themselves
 *     (an organ's vessels: the liver's portal and hepatic veins cross every slice) are outside
 *     the domain and keep stage 2's labels, so the LBF refines the organ's outer surface and not
 *     the parenchyma's rim around each vessel, which the reference counts as organ. By default
 *     (grow_out = 0) the refined region is clipped to the opened one, i.e. the LBF may only take
 *     voxels away. Free, it follows the fat partial-volume rim and same-density neighbours
 *     outward (stage 5 adds the one layer the voxel's own intensity supports); measured on the
 *     shared CT against
 *     TotalSegmentator (deepest points, stage 4 off, a leaked region grown with the one mean
 *     only): spleen 0.9221 opened, 0.8994 with the +-5 mm band free both ways, 0.9245 clipped;
 *     liver 0.9479, 0.9252, 0.9508. After stages 4 and 5,
 *     the part connected to the anchor, with its cavities filled.
 *  4. The LBF's removals kept only where the voxel's own intensity supports them (pv_restore).
 *     Where the organ meets a neighbour of nearly its density (the liver's contacts with the
 *     diaphragm and the other viscera: 10-35 HU apart, about the noise), the LBF's data term has
 *     little to go on and its length term shrinks the front, and on a coarse grid it takes one or
 *     two voxels (3-10 mm) of organ off along the whole contact. Each voxel the LBF took from
 *     stage 2's region is judged by eq. 23's fitting term on the voxel alone (lambda1 = lambda2):
 *     with f_in and f_out the local means (a box of half-width sqrt(3) sigma_mm: K_sigma's
 *     variance) of the organ (the refined region) and of the outside (the voxels outside stage
 *     2's region), the removal stands when I lies beyond the midpoint (f_in + f_out) / 2 on
 *     f_out's side by more than pv_margin_sd noise s.d. (lbf_noise_sd on the band), and the voxel
 *     goes back otherwise. Against fat (about 190 HU apart) that is a partial-volume fraction
 *     below 1/2 - 2 s / 190; against a near-density neighbour the evidence must exceed the noise,
 *     which the LBF's shaving there does not; at a neck cut in stage 2 (the outside of the organ's
 *     density) a removal stands only for a voxel 2 s darker than both. Repeated with f_in updated
 *     until no voxel goes back (at most ORGAN_PV_PASSES); the result stays inside stage 2's region.
 *  5. The partial-volume layer outside stage 2's region added where the voxel's own intensity
 *     supports it (pv_add). Region growing accepts a voxel by its local mean, and the box of a
 *     voxel on the organ's outline straddles the outside, so the last layer that is more organ
 *     than neighbour stays out (the LBF, clipped, cannot add it). One pass over the voxels outside
 *     stage 2's region with a 6-neighbour in the result along an axis where region growing's box
 *     has a width (rgrow_box_radii; none on a grid whose every voxel is wider than 2 mean_radius_mm,
 *     where region growing judges each voxel alone and stage 5 does not run): it is added when its own I lies in
 *     region growing's acceptance band about the result's mean (mean +- max(rg.k s.d., rg.min_tol))
 *     and, by stage 4's fits, box and margin with the sides swapped, beyond the midpoint on f_in's
 *     side by at least the margin, where f_in and f_out differ by at least twice the margin.
 *     Against fat that is a partial-volume fraction above 1/2 + 2 s / 190; against a neighbour of
 *     the organ's density nothing is added (the fits too close). One layer: the evidence is the
 *     voxel's own, so it is not propagated outward.
 * All distances are Euclidean millimetres through the voxel spacing (anisotropic CT respected);
 * the grid's border is not taken as outside (an organ cut by the field of view is not eroded
 * from the cut). Deterministic. */
#ifndef ORGAN_H
#define ORGAN_H

#include <stddef.h>

#include "lbf.h"
#include "rgrow.h"
#include "vol.h"

#define ORGAN_SCAN_MAX 64
#define ORGAN_PV_PASSES 16

struct organ_params {
  struct rgrow_params rg;   /* stage 1 (rgrow_params_default, adapt_radius_mm 10) */
  double open_min_mm;       /* smallest opening radius (always applied); default 2 (the profile:
                               --open-layers N = N in-plane voxels) */
  double open_max_mm;       /* largest radius scanned; default 8 */
  double open_depth_frac;   /* ... and at most this fraction of the anchor's depth; default 0.33 */
  double open_step_mm;      /* scan step; default 0.25 */
  double leak_drop;         /* relative one-step volume loss that marks a cut leak; default 0.15 */
  int refine;               /* 1: stage 3 (LBF); 0: stop after stage 2 */
  struct lbf_params lbf;    /* stage 3 (lbf_params_default; lo/hi are set from win_lo/win_hi) */
  double band_mm;           /* stage 3 band half-width; default 5 */
  double win_lo, win_hi;    /* stage 3 intensity window (HU); default -160, 240 */
  int grow_out;             /* 1: stage 3 may also add voxels; default 0 (it may only remove) */
  int pv_restore;           /* 1: stage 4 after stage 3; default 1 */
  double pv_margin_sd;      /* stage 4's and 5's margin in the noise s.d. (lbf_noise_sd); default 2 */
  int pv_add;               /* 1: stage 5 after stage 4; default 1 */
  double min_mean;          /* after stage 2, a region whose mean is below this is refused
                               (TP_ESEG) before the costly stage 3: a seed in fat; default
                               -HUGE_VAL (off; ct-organ sets its plausibility bound) */
};

struct organ_stats {
  double seed_depth_mm;     /* distance from the seed to the grown region's outside */
  int anchor[3];            /* the seed moved up the region's distance map (see stage 2) */
  double anchor_depth_mm;   /* its distance to the grown region's outside */
  long long grown_voxels;   /* after stage 1 */
  int adapted;              /* 1: the region grown with the adaptive trend was kept (stage 1) */
  long long given_back;     /* after a leak: cut-off voxels in the gaps of the trend's region,
                               added to it before its scan (stage 1) */
  long long readmitted;     /* after a leak: voxels of the cut-off part's thick parts that the
                               trend's region met broadly, readmitted to its domain (stage 1) */
  int trend_inside;         /* 1: after a leak whose trend was refused, the trend grown inside the
                               first region's cut was kept (stage 1) */
  long long opened_voxels;  /* after stage 2 */
  double open_mm;           /* opening radius used */
  double leak_drop;         /* the relative volume loss at open_mm (0 when no leak was cut) */
  int nscan;                /* radii scanned */
  double scan_r[ORGAN_SCAN_MAX];
  long long scan_v[ORGAN_SCAN_MAX]; /* V(r) */
  int lbf_ran;
  struct lbf_stats lbf;
  int crop_lo[3], crop_hi[3]; /* stage 3's box in img's voxels, [lo, hi) */
  long long band_voxels;
  long long lbf_removed;    /* voxels of stage 2's region stage 3 took off */
  long long pv_restored;    /* ... of which stage 4 gave back */
  long long pv_added;       /* voxels outside stage 2's region stage 5 added */
  double seconds_grow, seconds_open, seconds_refine;
};

void organ_params_default(struct organ_params *p);

/* Segments the organ holding voxel seed (i, j, k) of img (3-D, HU; borrowed). *out gets img's
 * dims and geometry, label 1 for the organ (caller frees: mask_free). st may be NULL. Returns 0,
 * TP_EINVAL (a 4-D volume, bad parameters), TP_ESEED (seed outside the grid), TP_ENOMEM or
 * TP_EEMPTY; err (may be NULL) says why. */
int organ_segment(const struct volume *img, const int seed[3], const struct organ_params *p,
                  struct mask *out, struct organ_stats *st, char *err, size_t errlen);

/* Squared Euclidean distance (mm^2) from every voxel to the nearest voxel where in == 0, through
 * the spacing sp; voxels beyond the grid do not count; with no such voxel every value is huge
 * (>= 1e30). The exact separable transform of Felzenszwalb and Huttenlocher (2012). d2 has
 * vol_nvox3(dim) floats. Returns 0 or TP_ENOMEM. */
int organ_edt2(const uint8_t *in, const int dim[3], const double sp[3], float *d2);

/* The opening by a ball of radius r mm of region m (nonzero = inside) that keeps the part holding
 * voxel index s (stage 2 for one radius): out (vol_nvox3(dim) bytes) gets 0/1. Returns the
 * voxels kept (0 when s is not deeper than r) or TP_ENOMEM. */
long long organ_open(const uint8_t *m, const int dim[3], const double sp[3], double r, size_t s,
                     uint8_t *out);

/* Stage 4 on one grid (dim, spacing sp): every voxel of region (stage 2's) that is not in res
 * (stage 3's result; updated in place) and lies in dom (NULL = everywhere) is given back unless,
 * with f_in and f_out the means of I over res and over the voxels of outside (nonzero: the
 * ones outside the region) in its box of half-width r_mm (at least one voxel per axis), both defined, I lies
 * beyond the midpoint (f_in + f_out) / 2 on f_out's side by more than margin; repeated with res
 * updated until nothing changes (at most ORGAN_PV_PASSES). Returns the voxels given back or
 * TP_ENOMEM. */
long long organ_pv_restore(const float *I, const uint8_t *region, const uint8_t *outside,
                           const uint8_t *dom, uint8_t *res, const int dim[3], const double sp[3],
                           double r_mm, double margin);

/* Stage 5 on one grid, one pass: every voxel not in region, in dom (NULL = everywhere), not on
 * the grid's border, with a 6-neighbour in res along an axis a where axes[a] != 0, is added to res (in place) when its I lies within
 * mean +- max(k_sd s.d., min_tol) of I over res and, with f_in and f_out as in organ_pv_restore
 * (res and outside, box of half-width r_mm), both defined and at least 2 margin apart, beyond
 * the midpoint on f_in's side by at least margin. Returns the voxels added or TP_ENOMEM. */
long long organ_pv_add(const float *I, const uint8_t *region, const uint8_t *outside, const uint8_t *dom,
                       uint8_t *res, const int dim[3], const double sp[3], double r_mm, double margin,
                       double k_sd, double min_tol, const int axes[3]);

#endif
