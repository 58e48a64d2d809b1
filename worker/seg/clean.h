/* clean: a segmentation mask made fit for meshing - the topology the anatomy has, not the
 * voxel noise's. One label (or every non-zero voxel) becomes a region mask: components below a
 * size removed, cavities filled, handles closed by a morphological closing or cut by an opening
 * where that removes a handle and nothing else, and each kept component its own region id
 * (1 = the largest). The thresholds are per profile (clean_opts_profile).
 *
 * Topology is measured as the mesher's surface has it: marching tetrahedra (mc.h) on the Kuhn
 * triangulation of the voxel grid joins two voxels exactly when they are 14-neighbours (the six
 * face neighbours and the eight along the split's diagonals, +-(1,1,0), +-(1,0,1), +-(0,1,1),
 * +-(1,1,1)), and the surface bounds a regular neighbourhood of the full subcomplex K spanned by
 * the label's voxel centres. So components, cavities (background components, also
 * 14-connected, that do not reach the grid's border) and the Euler characteristic chi(K) =
 * V - E + F - T (vertices, edges, triangles and tetrahedra of the Kuhn triangulation with every
 * corner in the label) give the surface's genus without extracting it: genus = (components +
 * cavities) - chi(K), summed over the surface's components as surf_check counts it.
 *
 * Pure stages over plain structs: no I/O. */
#ifndef CLEAN_H
#define CLEAN_H

#include <stddef.h>

#include "seg.h"
#include "vol.h"

struct clean_opts {
  int enabled;              /* 0: the mask is meshed as it is (one region) */
  double min_component_mm3; /* components smaller than this are removed (0: none) */
  int fill_cavities;        /* 1: background enclosed by the label is filled */
  double close_mm;          /* closing radius (0: none); a piece the closing adds is kept only
                               when it closes a handle (chi rises) and is at most max_piece_mm3 */
  double open_mm;           /* opening radius (0: none); a piece the opening removes is cut only
                               when that cuts a handle (chi rises) without splitting a component,
                               and it is at most max_piece_mm3 ("without eating the organ") */
  double max_piece_mm3;     /* the largest piece either may add or cut */
};

struct clean_report {
  int ran;                        /* 1 if clean_mask ran (enabled) */
  struct clean_opts used;         /* the thresholds it ran with */
  long voxels_before, voxels_after;
  int components_before, components_after; /* 14-connected, as the surface has them */
  int cavities_before, cavities_after;
  int genus_before, genus_after;  /* of the marching-tetrahedra surface */
  int small_removed;              /* components removed for their size (both passes) */
  long small_voxels;
  long cavity_voxels;             /* voxels filled in cavities (both passes) */
  int closed_pieces;              /* closing pieces kept, their voxels */
  long closed_voxels;
  int opened_pieces;              /* opening pieces cut, their voxels */
  long opened_voxels;
  int regions;                    /* region ids 1..regions in the output */
  int regions_merged;             /* components beyond 255 given region 255 */
  double seconds;
};

/* The profile's thresholds (documented in docs/algorithms.md, "Mask cleaning"). */
void clean_opts_profile(enum seg_profile p, struct clean_opts *o);

/* Cleans the voxels of in equal to label (every non-zero voxel when label is 0) into *out (on
 * in's grid and geometry; caller frees with mask_free): 0 background, 1..regions the kept
 * components by decreasing size. Order: small components removed, cavities filled, closing
 * pieces that close handles added, opening pieces that cut handles removed, then cavities and
 * small components once more. Returns 0, TP_EINVAL (bad options, label out of 0..255),
 * TP_EEMPTY (no voxel of the label, or none left) or TP_ENOMEM. */
int clean_mask(const struct mask *in, int label, const struct clean_opts *o, struct mask *out,
               struct clean_report *r, char *err, size_t errlen);

/* The topology of the voxels of m equal to label (every non-zero voxel when 0) as the
 * marching-tetrahedra surface has it: 14-connected components, cavities, genus. Returns 0,
 * TP_EINVAL or TP_ENOMEM. */
int clean_topology(const struct mask *m, int label, int *components, int *cavities, int *genus);

#endif
