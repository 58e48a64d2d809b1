/* surf: triangle surfaces (struct surface, surface.h): OFF reading and writing, the checks a
 * surface must pass before it is meshed, enclosed volume, area and Hausdorff distance.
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

/* Reads an OFF file (.off, or .off.gz / any gzip file, through zlib): "OFF", counts, vertices,
 * then faces; triangles only (a polygon with more corners is split as a fan). Comments (#) and
 * blank lines are skipped. *out is filled (caller frees with surface_free). Returns 0, TP_ENOENT,
 * TP_EIO, TP_ENOMEM or TP_EOFF (err says where). */
int surf_read_off(const char *path, struct surface *out, char *err, size_t errlen);
/* Writes s as OFF, gzip-compressed when path ends in ".gz", with %.17g coordinates (exact round
 * trip). Returns 0 or TP_EIO. */
int surf_write_off(const char *path, const struct surface *s, char *err, size_t errlen);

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

/* One-sided Hausdorff distance from a to b: the largest distance from a point of a to b,
 * sampled at a's vertices, edge midpoints and triangle centroids, found exactly per sample
 * (closest point on each nearby triangle through a uniform grid over b). *d receives it.
 * Returns 0, TP_EINVAL (an empty surface) or TP_ENOMEM. */
int surf_hausdorff1(const struct surface *a, const struct surface *b, double *d);
/* Symmetric Hausdorff: max of both one-sided distances. */
int surf_hausdorff(const struct surface *a, const struct surface *b, double *d);

/* A point locator over a surface's triangles (uniform grid), for closest-point queries. The
 * surface is borrowed and must outlive the locator. Returns 0, TP_EINVAL (empty) or TP_ENOMEM. */
struct surf_locator;
int surf_locator_new(const struct surface *s, struct surf_locator **out);
void surf_locator_free(struct surf_locator *l); /* NULL is a no-op */
/* Distance from p to the surface; q (may be NULL) receives the closest point, *tri (may be NULL)
 * the triangle it lies on. */
double surf_locator_closest(const struct surf_locator *l, const double *p, double *q, int *tri);
/* The same, looking only within maxd of p: HUGE_VAL (q and *tri untouched / -1) when no triangle
 * is that close. Much cheaper for small maxd. */
double surf_locator_closest_within(const struct surf_locator *l, const double *p, double maxd,
                                   double *q, int *tri);

/* Whether some point of the surface lies within maxd of p (stops at the first). */
int surf_locator_within(const struct surf_locator *l, const double *p, double maxd);

/* Exact: whether closed segment pq meets closed triangle abc (pred_orient3d only). */
int surf_seg_tri(const double *p, const double *q, const double *a, const double *b,
                 const double *c);
/* Exact: whether triangles s->tri[t] and s->tri[u] meet anywhere except in the vertices or the
 * edge they share (two triangles on the same three vertices always count). */
int surf_tri_tri(const struct surface *s, int t, int u);
/* The same test for two triangles given by vertex indices into xyz (for the remesher). */
int surf_tri_tri_v(const double *xyz, const int *t, const int *u);

#endif
