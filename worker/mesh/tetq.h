/* tetq: mesh quality inside the mesher (the paper's step 5): Delaunay refinement to a radius-edge
 * bound, then sliver elimination, on the mesher's working state (cst.h). Called by
 * cdt_mesh_surface; not for other callers. */
#ifndef TETQ_H
#define TETQ_H

#include <stddef.h>

struct cst;
struct cdt_opts;

struct tetq_stats {
  int refined; /* circumcentres inserted */
  int flipped; /* slivers removed by a flip */
  int pulled;  /* slivers removed by moving a vertex */
  int inserted; /* interior points inserted by the improvement stage */
};

/* refines and removes slivers among the inside tets of c (coloured, boundary recovered);
 * leaves c recovered and coloured. 0, TP_ERECOVER (Steiner cap), TP_ENOMEM. */
int tetq_improve(struct cst *c, const struct cdt_opts *o, struct tetq_stats *st, char *err,
                 size_t errlen);

#endif
