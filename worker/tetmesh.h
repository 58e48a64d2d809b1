/* tetmesh: a tetrahedral mesh, the plain struct the mesher produces and vtu.c writes.
 * Coordinates are patient LPS millimetres. Every tetrahedron (a,b,c,d) is positively oriented:
 * ((b-a) x (c-a)) . (d-a) > 0, which is also VTK's convention for cell type 10. */
#ifndef TETMESH_H
#define TETMESH_H

#include <stdint.h>

struct tetmesh {
  double *xyz;       /* owned: tetmesh_free(); 3*nv coordinates */
  int nv;            /* vertices */
  int *tet;          /* owned: 4*nt vertex indices, positively oriented */
  int nt;            /* tetrahedra */
  int *region;       /* owned, may be NULL: nt region labels (the mask label meshed) */
  uint8_t *boundary; /* owned, may be NULL: nv flags, 1 for a vertex on the boundary surface */
};

#endif
