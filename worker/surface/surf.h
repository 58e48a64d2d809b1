/* surf: triangle surfaces (struct surface, surface.h): the checks a surface must pass before it
 * is meshed, outward orientation, enclosed volume and area. OFF files: off.h; closest points and
 * Hausdorff distance: sloc.h.
 *
 * The checks are exact where they decide topology or intersection: manifoldness and orientation
 * are combinatorial, and self-intersection uses only the exact orient3d predicate (pred.h) on the
 * input coordinates. Outward orientation is decided per connected component from its signed
 * volume and how deeply it is nested in the others (a hollow ball's inner sphere faces inward). */
#ifndef SURF_H
#define SURF_H

#include <stddef.h>

#include "surface.h"

/* Frees both arrays and zeroes the struct; NULL or an already-freed surface is a no-op. */
void surface_free(struct surface *s);

struct surf_report {
  int nv, nt;               /* counts (vertices used by triangles) */
  long edges;               /* undirected edges */
  long bad_index;           /* triangles with an out-of-range or repeated vertex */
  long degenerate;          /* triangles with collinear corners (exactly) */
  long open_edges;          /* edges in one triangle */
  long nonmanifold_edges;   /* edges in more than two triangles */
  long inconsistent_edges;  /* edges whose two triangles run the same direction */
  long nonmanifold_vertices;/* vertices whose triangles form more than one fan */
  long self_intersections;  /* pairs of triangles that meet beyond their shared vertices/edge */
  int components;           /* connected components (through edges) */
  int inward_components;    /* components whose orientation disagrees with their nesting */
  int euler;                /* V - E + F over the whole surface */
  int genus;                /* sum over components of (2 - chi_c) / 2 (valid when manifold) */
  double volume;            /* enclosed volume, mm^3 (divergence theorem) */
  double area;              /* mm^2 */
};

/* Checks that s is a closed, consistently and outwardly oriented 2-manifold without
 * self-intersection; fills *r (always). Returns 0 when every check passes, TP_ESURFACE (topology
 * or orientation), TP_ESELFX (self-intersection; topology is fine) or TP_ENOMEM; err says what
 * failed first. The intersection test is skipped (self_intersections = -1) when the topology
 * already failed. */
int surf_check(const struct surface *s, struct surf_report *r, char *err, size_t errlen);

/* Reverses the triangles of every component that faces inward (surf_check's outward rule), e.g.
 * for surfaces whose writer used the opposite winding. *flipped receives the number of components
 * reversed. Returns 0 when s is then a valid surface, else surf_check's error (s unchanged). */
int surf_orient_outward(struct surface *s, int *flipped, char *err, size_t errlen);

/* Signed enclosed volume (positive for an outward closed surface), summed about the bounding
 * box centre to limit cancellation (divergence theorem: V = 1/6 sum a . (b x c)). */
double surf_volume(const struct surface *s);
double surf_area(const struct surface *s);

/* Exact: whether closed segment pq meets closed triangle abc (pred_orient3d only). */
int surf_seg_tri(const double *p, const double *q, const double *a, const double *b,
                 const double *c);
/* Exact: whether triangles s->tri[t] and s->tri[u] meet anywhere except in the vertices or the
 * edge they share (two triangles on the same three vertices always count). */
int surf_tri_tri(const struct surface *s, int t, int u);
/* The same test for two triangles given by vertex indices into xyz (for the remesher). */
int surf_tri_tri_v(const double *xyz, const int *t, const int *u);

#endif
