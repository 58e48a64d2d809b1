/* mc: the boundary surface of one label of a mask, as a closed oriented 2-manifold.
 *
 * Method: marching tetrahedra on the Kuhn (Freudenthal) triangulation of the voxel-centre grid,
 * padded with one layer of background. Every cube is split into the same six tetrahedra around
 * its (0,0,0)-(1,1,1) diagonal, so neighbouring cubes agree on each shared face's diagonal and
 * the split is a triangulation of the whole padded grid. On it the 0/1 label indicator, linearly
 * interpolated, is a piecewise-linear function, and its level set at 1/2 (which passes through no
 * grid point) is a closed, embedded 2-manifold: each tetrahedron holds one triangle or one planar
 * quad, pieces in neighbouring tetrahedra meet exactly along shared faces, and the level set of a
 * PL function at a regular value cannot pinch or cross itself. This is why it was chosen over
 * classic marching cubes (whose face ambiguities need the MC33 table to be consistent): the
 * guarantee is structural, there is no ambiguous case. Voxels that touch only along an edge or
 * a corner are joined when they lie along the split's diagonal direction and kept apart
 * otherwise (a fixed, consistent choice). Vertices sit at edge midpoints; every triangle faces
 * out of the label (right-hand rule), also when ijk_to_lps flips handedness. Several components,
 * cavities and handles come out as they are in the mask. */
#ifndef MC_H
#define MC_H

#include <stddef.h>

#include "surface.h"
#include "vol.h"

/* Extracts the surface of the voxels equal to label (any non-zero voxel when label is 0), in
 * patient LPS millimetres through m->ijk_to_lps. *out is filled (caller frees with surface_free).
 * Returns 0, TP_EINVAL (label out of 0..255), TP_EEMPTY (no such voxel) or TP_ENOMEM. */
int mc_extract(const struct mask *m, int label, struct surface *out, char *err, size_t errlen);

#endif
