/* sloc: a point locator over a surface's triangles (closest point, distance within a bound) and
 * the Hausdorff distance between two surfaces, both through the uniform grid of tgrid.h. */
#ifndef SLOC_H
#define SLOC_H

#include "surface.h"

/* One-sided Hausdorff distance from a to b: the largest distance from a point of a to b,
 * sampled at a's vertices, edge midpoints and triangle centroids, exact (closest point on each
 * nearby triangle through a uniform grid over b) for every sample that is farther from b than
 * the largest found before it; the others are only tested to lie within it. *d receives it.
 * Returns 0, TP_EINVAL (an empty surface) or TP_ENOMEM. */
int sloc_hausdorff1(const struct surface *a, const struct surface *b, double *d);
/* The same, with the number of samples measured (not only tested) into *measured (may be NULL):
 * those farther from b than every sample before them, some tens on a remeshed surface and its
 * input against the 7 per triangle of a that a search of every sample makes. */
int sloc_hausdorff1_count(const struct surface *a, const struct surface *b, double *d, long *measured);
/* Symmetric Hausdorff: max of both one-sided distances. */
int sloc_hausdorff(const struct surface *a, const struct surface *b, double *d);

/* A point locator over a surface's triangles (uniform grid), for closest-point queries. The
 * surface is borrowed and must outlive the locator. Returns 0, TP_EINVAL (empty) or TP_ENOMEM. */
struct sloc;
int sloc_new(const struct surface *s, struct sloc **out);
void sloc_free(struct sloc *l); /* NULL is a no-op */
/* Distance from p to the surface; q (may be NULL) receives the closest point, *tri (may be NULL)
 * the triangle it lies on. */
double sloc_closest(const struct sloc *l, const double *p, double *q, int *tri);
/* The same, looking only within maxd of p: HUGE_VAL (q and *tri untouched / -1) when no triangle
 * is that close. Much cheaper for small maxd. */
double sloc_closest_within(const struct sloc *l, const double *p, double maxd, double *q,
                           int *tri);

/* Whether some point of the surface lies within maxd of p (stops at the first). */
int sloc_within(const struct sloc *l, const double *p, double maxd);

#endif
