/* sloc: closest points on a surface through the triangle grid, and the Hausdorff distance
 * (see sloc.h). */
#include "sloc.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "geom.h"
#include "tgrid.h"
#include "tp_err.h"

static double grid_closest(const struct tgrid *g, const struct surface *s, const double *p,
                           double *qbest, int *tbest)
{
  int c0[3];
  for (int k = 0; k < 3; k++) c0[k] = tgrid_cell(g, p[k], k);
  double best = DBL_MAX, q[3];
  int bt = -1;
  int rmax = g->n[0] + g->n[1] + g->n[2];
  long visited = 0;
  for (int r = 0; r <= rmax; r++) {
    /* far from the surface the rings cost more than a scan of every triangle: scan instead */
    if (visited > s->nt) {
      for (int t = 0; t < s->nt; t++) {
        const int *f = s->tri + 3 * (size_t)t;
        double d2 = geom_tri_closest(p, s->xyz + 3 * (size_t)f[0], s->xyz + 3 * (size_t)f[1],
                                   s->xyz + 3 * (size_t)f[2], q);
        if (d2 < best) {
          best = d2;
          bt = t;
          if (qbest) memcpy(qbest, q, sizeof q);
        }
      }
      break;
    }
    for (int z = c0[2] - r; z <= c0[2] + r; z++) {
      if (z < 0 || z >= g->n[2]) continue;
      for (int y = c0[1] - r; y <= c0[1] + r; y++) {
        if (y < 0 || y >= g->n[1]) continue;
        int edge = (z == c0[2] - r || z == c0[2] + r || y == c0[1] - r || y == c0[1] + r);
        for (int x = c0[0] - r; x <= c0[0] + r; x += (edge || r == 0) ? 1 : 2 * r) {
          if (x < 0 || x >= g->n[0]) continue;
          size_t c = (size_t)x + (size_t)g->n[0] * ((size_t)y + (size_t)g->n[1] * z);
          visited++;
          for (int i = g->start[c]; i < g->start[c + 1]; i++) {
            const int *f = s->tri + 3 * (size_t)g->item[i];
            double d2 = geom_tri_closest(p, s->xyz + 3 * (size_t)f[0], s->xyz + 3 * (size_t)f[1],
                                       s->xyz + 3 * (size_t)f[2], q);
            if (d2 < best) {
              best = d2;
              bt = g->item[i];
              if (qbest) memcpy(qbest, q, sizeof q);
            }
          }
        }
      }
    }
    double reach = r * g->h;
    if (best < DBL_MAX && sqrt(best) <= reach) break;
  }
  if (tbest) *tbest = bt;
  return sqrt(best);
}

struct sloc {
  struct tgrid g;
  const struct surface *s; /* borrowed */
  double *box;             /* owned: 6 per triangle, for a cheap reject before the distance */
};

/* squared distance from p to the box b (lo, hi); 0 inside */
static double box_d2(const double *b, const double *p)
{
  double d2 = 0;
  for (int k = 0; k < 3; k++) {
    double g = p[k] < b[k] ? b[k] - p[k] : p[k] > b[3 + k] ? p[k] - b[3 + k] : 0;
    d2 += g * g;
  }
  return d2;
}

int sloc_new(const struct surface *s, struct sloc **out)
{
  *out = NULL;
  if (s->nt <= 0) return TP_EINVAL;
  struct sloc *l = calloc(1, sizeof *l);
  if (!l) return TP_ENOMEM;
  int rc = tgrid_build(&l->g, s);
  l->box = malloc(6 * (size_t)s->nt * sizeof(double));
  if (rc || !l->box) {
    tgrid_free(&l->g);
    free(l->box);
    free(l);
    return rc ? rc : TP_ENOMEM;
  }
  for (int t = 0; t < s->nt; t++)
    tgrid_tri_box(s, t, l->box + 6 * (size_t)t, l->box + 6 * (size_t)t + 3);
  l->s = s;
  *out = l;
  return 0;
}

void sloc_free(struct sloc *l)
{
  if (!l) return;
  tgrid_free(&l->g);
  free(l->box);
  free(l);
}

double sloc_closest(const struct sloc *l, const double *p, double *q, int *tri)
{
  return grid_closest(&l->g, l->s, p, q, tri);
}

int sloc_within(const struct sloc *l, const double *p, double maxd)
{
  const struct tgrid *g = &l->g;
  const struct surface *s = l->s;
  double x[3], m2 = maxd * maxd;
  int c[3];
  for (int k = 0; k < 3; k++) c[k] = tgrid_cell(g, p[k], k);
  /* the point's own cell first (almost always decides), then the others within maxd */
  for (int pass = 0; pass < 2; pass++) {
    int c0[3], c1[3];
    for (int k = 0; k < 3; k++) {
      c0[k] = pass ? tgrid_cell(g, p[k] - maxd, k) : c[k];
      c1[k] = pass ? tgrid_cell(g, p[k] + maxd, k) : c[k];
    }
    for (int z = c0[2]; z <= c1[2]; z++)
      for (int y = c0[1]; y <= c1[1]; y++)
        for (int xx = c0[0]; xx <= c1[0]; xx++) {
          if (pass && xx == c[0] && y == c[1] && z == c[2]) continue;
          size_t cell = (size_t)xx + (size_t)g->n[0] * ((size_t)y + (size_t)g->n[1] * z);
          for (int i = g->start[cell]; i < g->start[cell + 1]; i++) {
            if (box_d2(l->box + 6 * (size_t)g->item[i], p) > m2) continue;
            const int *f = s->tri + 3 * (size_t)g->item[i];
            if (geom_tri_closest(p, s->xyz + 3 * (size_t)f[0], s->xyz + 3 * (size_t)f[1],
                               s->xyz + 3 * (size_t)f[2], x) <= m2)
              return 1;
          }
        }
  }
  return 0;
}

double sloc_closest_within(const struct sloc *l, const double *p, double maxd, double *q,
                           int *tri)
{
  const struct tgrid *g = &l->g;
  const struct surface *s = l->s;
  int c0[3], c1[3];
  for (int k = 0; k < 3; k++) {
    c0[k] = tgrid_cell(g, p[k] - maxd, k);
    c1[k] = tgrid_cell(g, p[k] + maxd, k);
  }
  double best = maxd * maxd, x[3];
  int bt = -1;
  for (int z = c0[2]; z <= c1[2]; z++)
    for (int y = c0[1]; y <= c1[1]; y++)
      for (int xx = c0[0]; xx <= c1[0]; xx++) {
        size_t c = (size_t)xx + (size_t)g->n[0] * ((size_t)y + (size_t)g->n[1] * z);
        for (int i = g->start[c]; i < g->start[c + 1]; i++) {
          if (box_d2(l->box + 6 * (size_t)g->item[i], p) > best) continue;
          const int *f = s->tri + 3 * (size_t)g->item[i];
          double d2 = geom_tri_closest(p, s->xyz + 3 * (size_t)f[0], s->xyz + 3 * (size_t)f[1],
                                     s->xyz + 3 * (size_t)f[2], x);
          if (d2 <= best) {
            best = d2;
            bt = g->item[i];
            if (q) memcpy(q, x, sizeof x);
          }
        }
      }
  if (tri) *tri = bt;
  return bt < 0 ? HUGE_VAL : sqrt(best);
}

int sloc_hausdorff1(const struct surface *a, const struct surface *b, double *d)
{
  return sloc_hausdorff1_count(a, b, d, NULL);
}

int sloc_hausdorff1_count(const struct surface *a, const struct surface *b, double *d, long *measured)
{
  struct sloc *l;
  long n = 0;
  *d = 0;
  if (measured) *measured = 0;
  if (a->nt <= 0 || b->nt <= 0) return TP_EINVAL;
  int rc = sloc_new(b, &l);
  if (rc) return rc;
  double m = 0;
  for (int t = 0; t < a->nt; t++) {
    const double *P[3];
    for (int k = 0; k < 3; k++) P[k] = a->xyz + 3 * (size_t)a->tri[3 * t + k];
    double q[3];
    for (int i = 0; i < 7; i++) {
      /* corners (each vertex is sampled from every triangle: cheap, simple), midpoints, centroid */
      for (int k = 0; k < 3; k++) {
        if (i < 3) q[k] = P[i][k];
        else if (i < 6) q[k] = 0.5 * (P[i - 3][k] + P[(i - 2) % 3][k]);
        else q[k] = (P[0][k] + P[1][k] + P[2][k]) / 3.0;
      }
      /* a sample with b within the maximum so far cannot raise it: only those beyond are
       * measured (almost none once m is near the true distance; the maximum is the same) */
      if (m > 0 && sloc_within(l, q, m)) continue;
      n++;
      double x = sloc_closest(l, q, NULL, NULL);
      if (x > m) m = x;
    }
  }
  sloc_free(l);
  *d = m;
  if (measured) *measured = n;
  return 0;
}

int sloc_hausdorff(const struct surface *a, const struct surface *b, double *d)
{
  double x, y;
  int rc = sloc_hausdorff1(a, b, &x);
  if (!rc) rc = sloc_hausdorff1(b, a, &y);
  *d = rc ? 0 : fmax(x, y);
  return rc;
}
