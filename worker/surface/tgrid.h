/* tgrid: a uniform grid over a surface's triangles (each triangle listed in every cell its bounding
 * box touches), the spatial index of the surface checks (surf.c: self-intersection, nesting rays)
 * and of the point locator (sloc.c). The cell size is about the mean triangle extent, grown until
 * there are at most about four cells per triangle. */
#ifndef TGRID_H
#define TGRID_H

#include <float.h>
#include <stddef.h>

#include "surface.h"

struct tgrid {
  double lo[3], h; /* origin and cell size */
  int n[3];        /* cells per axis */
  int *start;      /* owned: n0*n1*n2+1 offsets into item */
  int *item;       /* owned: triangle ids */
};

/* Builds g over s's triangles (g is zeroed first; an empty surface gives an empty grid). Returns 0
 * or TP_ENOMEM; in both cases tgrid_free(g) releases what was allocated. */
int tgrid_build(struct tgrid *g, const struct surface *s);
void tgrid_free(struct tgrid *g);

/* The bounding box of triangle t. */
static inline void tgrid_tri_box(const struct surface *s, int t, double lo[3], double hi[3])
{
  for (int k = 0; k < 3; k++) {
    lo[k] = DBL_MAX;
    hi[k] = -DBL_MAX;
  }
  for (int c = 0; c < 3; c++)
    for (int k = 0; k < 3; k++) {
      double x = s->xyz[3 * (size_t)s->tri[3 * t + c] + k];
      if (x < lo[k]) lo[k] = x;
      if (x > hi[k]) hi[k] = x;
    }
}

/* The cell index along axis k of coordinate x, clamped to the grid. */
static inline int tgrid_cell(const struct tgrid *g, double x, int k)
{
  double f = (x - g->lo[k]) / g->h;
  int i = f < 0 ? 0 : f >= g->n[k] ? g->n[k] - 1 : (int)f;
  return i;
}

#endif
