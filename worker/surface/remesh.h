/* remesh: isotropic remeshing of a closed triangle surface to a target edge length, so that the
 * tetrahedra are not bound to marching cubes' thin triangles.
 *
 * Method: Botsch & Kobbelt, "A remeshing approach to multiresolution modeling" (SGP 2004): each
 * pass splits edges longer than 4/3 L, collapses edges shorter than 4/5 L, flips edges towards
 * valence 6 (valence 4 on the boundary does not occur: the surface is closed), and moves every
 * vertex tangentially towards the centroid of its neighbours; every new or moved vertex is put
 * back onto the reference (input) surface by closest-point projection. Every operation is checked
 * locally before it is applied and refused if it would break a guarantee:
 *   - manifold: the link condition for collapses, no existing edge for flips, valence >= 3;
 *   - no self-intersection: each new triangle is tested exactly (surf_tri_tri_v, orient3d) against
 *     every live triangle near it (a uniform grid) and against the other new ones;
 *   - orientation: no new triangle turns by more than 90 degrees against the one it replaces;
 *   - folds: the angle between two adjacent faces along every edge the operation makes or
 *     changes (180 degrees flat, 0 for a fold; taken unsigned, min(interior, exterior), so it
 *     bounds the interior dihedral angle of the surface from below) stays at least
 *     min(min_fold, the smallest such angle along the edges of the triangles it replaces): a
 *     tetrahedron inside a wedge of angle a has a dihedral angle <= a, so the remesher never
 *     makes the surface harder to mesh than marching cubes made it;
 *   - distance: new triangles' corners, midpoints and centroids lie within max_dist of the
 *     reference, and every reference vertex near the change stays within max_dist of the result.
 * So the output is a closed oriented 2-manifold free of self-intersection whenever the input is,
 * with the same topology, within max_dist (Hausdorff, as sloc_hausdorff samples it), and its
 * smallest adjacent-face angle (remesh_min_fold_angle) is at least min(min_fold, the input's).
 *
 * After the passes, a cleanup for the tetrahedra that will rest on the surface: a mesher that keeps
 * the surface cannot move its vertices, so a tetrahedron whose four vertices the surface fixes
 * (the tip of a vertex of valence 3, whose three faces only it can hold; the "ear" on a convex edge,
 * holding the edge's two faces) has the angles the surface gives it. Tips whose tetrahedron has a
 * dihedral angle outside [tip_goal, 180 - tip_goal] are removed (three faces become one),
 * flipped to valence 4, or else a link vertex collapsed into the tip or the tip moved over its
 * base; ears of folded edges below tip_goal are cut (the edge flipped) or else an apex moved to
 * stand over the edge; thin triangles flipped (never into a tip below tip_goal) or collapsed, each operation under the same checks (its orientation test
 * relaxed to the replaced patch's normal, for flips across a crease), within max(max_dist,
 * clean_dist). remesh_stats reports what it did and the distance kept (Hausdorff and mean). */
#ifndef REMESH_H
#define REMESH_H

#include <stddef.h>

#include "surface.h"

struct remesh_opts {
  double edge;     /* target edge length L, mm (> 0) */
  double max_dist; /* bound on the distance to the reference, mm (> 0) */
  int passes;      /* split/collapse/flip/smooth passes (default 5) */
  double min_fold; /* degrees: smallest adjacent-face angle an operation may make (default 30;
                      <= 0 turns the check off) */
  double thin;     /* degrees: after the passes, triangles with an angle below this are flipped
                      or collapsed (default 25; <= 0: no cleanup at all) */
  double tip_goal; /* degrees: after the passes, tips (vertices of valence 3, whose tetrahedron
                      the surface fixes) with a dihedral angle outside [tip_goal, 180 - tip_goal]
                      are removed, flipped to valence 4, collapsed into or moved (default 20) */
  int reshape;     /* 1: where a real feature refuses a tip's removal or flip, or an ear's cut,
                      the cleanup reshapes it (a link vertex collapsed into the tip, a flip to
                      valence 4 above tip_goal, the tip or the ear's apex moved along the
                      reference), and no thin-triangle flip makes a tip below tip_goal; 0: only
                      the removals, flips and cuts (default 0) */
  double clean_dist; /* mm: the distance bound of that cleanup, when above max_dist (default 0:
                        max_dist) */
  void (*progress)(void *ctx, double fraction); /* optional: after each pass, passes done / passes */
  void *progress_ctx; /* borrowed, passed to progress */
};

struct remesh_stats {
  int nt_in, nt_out;         /* triangles before and after */
  long splits, collapses, flips, moves; /* operations applied */
  long refused;              /* operations refused by a local check */
  double min_angle;          /* smallest triangle angle of the result, degrees */
  double min_fold_in, min_fold; /* remesh_min_fold_angle of the input and of the result */
  long tips_removed;         /* valence-3 vertices removed by the cleanup */
  long ears_cut;             /* convex edges flipped by the cleanup (their tetrahedron cut off) */
  long cleanups;             /* cleanup operations applied (tips, ears, flips and collapses) */
  double dist_max;           /* symmetric Hausdorff distance result <-> input, mm (sampled as
                                sloc_hausdorff samples) */
  double dist_mean;          /* mean distance from the result to the input, mm: area-weighted
                                over the result's triangles, each at its centroid and edge
                                midpoints (its vertices lie on the input) */
  long dist_measured;        /* samples dist_max measured, both ways (sloc_hausdorff1_count):
                                a handful, the others only tested within the maximum so far */
};

/* Defaults: edge 0 (the caller must set it), max_dist 0 (must be set), passes 5, min_fold 30,
 * thin 25, tip_goal 20, reshape 0, clean_dist 0. */
void remesh_opts_default(struct remesh_opts *o);

/* Remeshes ref (a valid closed surface, e.g. marching tetrahedra's) into *out (caller frees with
 * surface_free). st may be NULL. Returns 0, TP_EINVAL (bad options or an empty surface) or
 * TP_ENOMEM. */
int remesh_surface(const struct surface *ref, const struct remesh_opts *o, struct surface *out,
                   struct remesh_stats *st, char *err, size_t errlen);

/* The smallest angle between two adjacent faces of s over all its edges, degrees: 180 minus the
 * angle between the two faces' normals (180 for a flat surface, near 0 for a fold either way), so
 * min(interior, exterior) dihedral angle of the surface along the edge and a lower bound on the
 * interior one. 180 for an empty surface; -1 if some edge is not in exactly two faces running it
 * in opposite directions (not a closed oriented manifold) or a face is degenerate, or on ENOMEM. */
double remesh_min_fold_angle(const struct surface *s);

#endif
