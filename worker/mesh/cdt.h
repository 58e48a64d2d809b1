/* cdt: the tetrahedral mesh of the region a closed surface encloses (the paper's steps 1-7),
 * boundary recovery and colouring; the quality stage (tetq.c) runs inside cdt_mesh_surface.
 *
 * Pipeline: (1) the Delaunay triangulation of the surface vertices (dt3.c); (2) boundary recovery:
 * each surface triangle is a "subface"; a subface missing from the triangulation is recovered by
 * Steiner points on the surface (a missing edge is split at its midpoint, a triangle whose edges
 * are present but which is itself missing at its circumcentre), each insertion checked for the
 * subfaces its cavity would destroy, until every subface is a face of the triangulation (the
 * boundary is then the input surface or a subdivision of it); (3) colouring: a flood fill from the
 * infinite vertex that flips colour at each subface, so the region is the points inside an odd
 * number of shells (several components, nested cavities); (4) with the quality stage, the tets
 * outside are dropped (one ghost slot stands for them), then Delaunay refinement to a radius-edge
 * bound inside the region and sliver elimination (tetq.h); (5) extraction of the coloured
 * tetrahedra. The triangulation stays Delaunay through (2) (Steiner points make the recovered
 * boundary a conforming one, so no flip is ever needed to restore the surface) and constrained
 * Delaunay in the refinement of (4); the sliver elimination of (4) then flips, smooths and inserts
 * points without the Delaunay property, inside the region only, never changing the boundary. */
#ifndef CDT_H
#define CDT_H

#include <stddef.h>

#include "surface.h"
#include "tetmesh.h"

struct cdt_opts {
  double radius_edge;  /* refine tets whose circumradius / shortest edge exceeds this (0: none) */
  double min_dihedral; /* sliver elimination target, degrees (0: none) */
  double max_dihedral; /* sliver elimination target, degrees (180: none) */
  int max_steiner;     /* cap on Steiner points (recovery + refinement); 0: 20 x input vertices */
  int quality;         /* 0: recovery and colouring only (the constrained Delaunay mesh) */
  int sliver_refine;   /* circumcentre insertions allowed per pass for tets that are bad only by
                          their dihedral angles (0: such tets are left to sliver elimination) */
};

#define CDT_HIST_BINS 18 /* dihedral histograms, 10-degree bins */

struct cdt_stats {
  int nv_input;        /* surface vertices */
  int steiner;         /* Steiner points added, all stages */
  int steiner_surface; /* of which on the surface (recovery and encroachment splits) */
  int lost_edges;      /* subsegment splits done for missing edges during recovery */
  int lost_faces;      /* subfaces found missing during recovery (counted per detection) */
  int refined;         /* circumcentres inserted by refinement */
  int slivers_flipped; /* slivers removed by a local reconnection (flip) */
  int slivers_pulled;  /* slivers removed by moving ("pulling") one of their vertices */
  int slivers_inserted; /* slivers removed by inserting an interior point (a star-shaped cavity) */
  int nt;              /* tetrahedra in the result */
  double min_dihedral, max_dihedral;          /* of the result, degrees */
  double t_delaunay, t_recover, t_quality;    /* seconds */
  long hist_before[CDT_HIST_BINS];            /* min dihedral per tet, after recovery */
  long hist_after[CDT_HIST_BINS];             /* and in the result */
  int quality_fallback;    /* 1: the quality stage failed (quality_error says why) and the
                              result is the recovery-only mesh */
  char quality_error[256];
};

/* defaults that meet the project's quality bars (min dihedral >= 15, max <= 160) */
void cdt_opts_default(struct cdt_opts *o);

/* Meshes the region enclosed by the closed, outward-oriented surface s (several components and
 * nested cavities allowed: the region is what lies inside an odd number of shells). On success
 * *out is filled (caller frees with tetmesh_free): region = 1 for every tet, boundary flags the
 * surface vertices, and the boundary faces of the result are the input triangles or a subdivision
 * of them. st (may be NULL) gets the statistics. Returns 0; TP_EINVAL (bad options), TP_ESURFACE
 * (duplicate vertices, coplanar input, inconsistent or open surface found by the colouring),
 * TP_ERECOVER (the Steiner cap was reached, or a split point fell on an existing vertex, before
 * the boundary was recovered), TP_ENOMEM;
 * err says what happened. */
int cdt_mesh_surface(const struct surface *s, const struct cdt_opts *o, struct tetmesh *out,
                     struct cdt_stats *st, char *err, size_t errlen);

#endif
