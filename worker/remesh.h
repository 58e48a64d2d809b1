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
 *   - distance: new triangles' corners, midpoints and centroids lie within max_dist of the
 *     reference, and every reference vertex near the change stays within max_dist of the result.
 * So the output is a closed oriented 2-manifold free of self-intersection whenever the input is,
 * with the same topology, and within max_dist (Hausdorff, as surf_hausdorff samples it). */
#ifndef REMESH_H
#define REMESH_H

#include <stddef.h>

#include "surface.h"

struct remesh_opts {
  double edge;     /* target edge length L, mm (> 0) */
  double max_dist; /* bound on the distance to the reference, mm (> 0) */
  int passes;      /* split/collapse/flip/smooth passes (default 5) */
};

struct remesh_stats {
  int nt_in, nt_out;         /* triangles before and after */
  long splits, collapses, flips, moves; /* operations applied */
  long refused;              /* operations refused by a local check */
  double min_angle;          /* smallest triangle angle of the result, degrees */
};

/* Defaults: edge 0 (the caller must set it), max_dist 0 (must be set), passes 5. */
void remesh_opts_default(struct remesh_opts *o);

/* Remeshes ref (a valid closed surface, e.g. marching tetrahedra's) into *out (caller frees with
 * surface_free). st may be NULL. Returns 0, TP_EINVAL (bad options or an empty surface) or
 * TP_ENOMEM. */
int remesh_surface(const struct surface *ref, const struct remesh_opts *o, struct surface *out,
                   struct remesh_stats *st, char *err, size_t errlen);

#endif
