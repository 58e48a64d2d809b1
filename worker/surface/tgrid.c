/* tgrid: the uniform grid over triangles (see tgrid.h). */
#include "tgrid.h"

#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "tp_err.h"

void tgrid_free(struct tgrid *g)
{
  free(g->start);
  free(g->item);
  g->start = g->item = NULL;
}

int tgrid_build(struct tgrid *g, const struct surface *s)
{
  double lo[3] = {DBL_MAX, DBL_MAX, DBL_MAX}, hi[3] = {-DBL_MAX, -DBL_MAX, -DBL_MAX}, el = 0;
  memset(g, 0, sizeof *g);
  for (int t = 0; t < s->nt; t++) {
    double a[3], b[3];
    tgrid_tri_box(s, t, a, b);
    for (int k = 0; k < 3; k++) {
      if (a[k] < lo[k]) lo[k] = a[k];
      if (b[k] > hi[k]) hi[k] = b[k];
      el += b[k] - a[k];
    }
  }
  if (s->nt == 0) return 0;
  double h = 1.0 * el / (3.0 * s->nt);
  double ext = fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
  if (!(h > 0)) h = ext > 0 ? ext : 1.0;
  for (;;) { /* at most ~4 cells per triangle */
    double c = 1;
    for (int k = 0; k < 3; k++) c *= floor((hi[k] - lo[k]) / h) + 1;
    if (c <= 4.0 * s->nt + 64) break;
    h *= 1.26;
  }
  g->h = h;
  for (int k = 0; k < 3; k++) {
    g->lo[k] = lo[k];
    g->n[k] = (int)floor((hi[k] - lo[k]) / h) + 1;
  }
  size_t nc = (size_t)g->n[0] * g->n[1] * g->n[2];
  g->start = calloc(nc + 1, sizeof(int));
  if (!g->start) return TP_ENOMEM;
  long total = 0;
  for (int pass = 0; pass < 2; pass++) {
    for (int t = 0; t < s->nt; t++) {
      double a[3], b[3];
      int c0[3], c1[3];
      tgrid_tri_box(s, t, a, b);
      for (int k = 0; k < 3; k++) {
        c0[k] = tgrid_cell(g, a[k], k);
        c1[k] = tgrid_cell(g, b[k], k);
      }
      for (int z = c0[2]; z <= c1[2]; z++)
        for (int y = c0[1]; y <= c1[1]; y++)
          for (int x = c0[0]; x <= c1[0]; x++) {
            size_t c = (size_t)x + (size_t)g->n[0] * ((size_t)y + (size_t)g->n[1] * z);
            if (pass == 0) g->start[c + 1]++;
            else g->item[g->start[c]++] = t;
          }
    }
    if (pass == 0) {
      for (size_t c = 0; c < nc; c++) g->start[c + 1] += g->start[c];
      total = g->start[nc];
      if (total > INT_MAX) return TP_ENOMEM;
      g->item = malloc((size_t)(total + 1) * sizeof(int));
      if (!g->item) return TP_ENOMEM;
    }
  }
  /* pass 2 advanced each start to the next cell's start: shift back */
  for (size_t c = nc; c > 0; c--) g->start[c] = g->start[c - 1];
  g->start[0] = 0;
  return 0;
}
