/* surface: a triangle surface, the plain struct between marching cubes, remeshing and the
 * mesher. Coordinates are patient LPS millimetres (see vol.h); triangles are oriented with the
 * right-hand normal pointing out of the enclosed region. */
#ifndef SURFACE_H
#define SURFACE_H

struct surface {
  double *xyz; /* owned: surface_free(); 3*nv coordinates */
  int nv;      /* vertices */
  int *tri;    /* owned: surface_free(); 3*nt vertex indices, outward-facing right-hand order */
  int nt;      /* triangles */
};

#endif
