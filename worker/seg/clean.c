/* clean: components, cavities, handles and regions of a mask before meshing (clean.h).
 *
 * DESIGN: everything runs on a crop (the label's box grown by the morphology's reach plus two
 * voxels of background, so that the crop's border is background and what lies beyond it cannot
 * matter). Morphology is by the exact Euclidean distance transform in millimetres (separable
 * lower envelope of parabolas, Felzenszwalb and Huttenlocher 2012, "Distance transforms of
 * sampled functions", section 2), so an anisotropic CT grid erodes by the same mm along every
 * axis. The opening and closing are never applied whole: their difference with the mask is
 * split into 14-connected pieces and each piece is judged by the change of chi(K) it makes,
 * computed locally (only simplices with a corner in the piece change): a closing piece is added
 * when chi rises (a tunnel plugged, a cavity sealed); an opening piece is cut when chi rises and
 * the cut keeps the component whole - the piece joins the part of the mask the opening keeps
 * (the "core") to itself, or joins two core parts that another kept piece joins already
 * (union-find over the core's components, the larger pieces kept first). A flap of the organ
 * thinner than the radius leaves chi as it is and stays. */
#include "clean.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "clock.h"
#include "tp_err.h"

void clean_opts_profile(enum seg_profile p, struct clean_opts *o)
{
  memset(o, 0, sizeof *o);
  o->enabled = 1;
  o->fill_cavities = 1;
  switch (p) {
  case SEG_CT_BONE: /* cortical gaps and marrow holes of a few voxels; bones touch along joints */
    o->min_component_mm3 = 100;
    o->close_mm = 3;
    o->open_mm = 1.5;
    o->max_piece_mm3 = 2000;
    break;
  case SEG_CT_ORGAN: /* one organ: a ball; vessels at the hilum and noise make the handles */
    o->min_component_mm3 = 1000;
    o->close_mm = 4;
    o->open_mm = 3;
    o->max_piece_mm3 = 4000;
    break;
  case SEG_MR_BRAIN:
    o->min_component_mm3 = 100;
    o->close_mm = 1;
    o->open_mm = 1;
    o->max_piece_mm3 = 100;
    break;
  case SEG_GENERIC:
  default:
    o->min_component_mm3 = 10;
    break;
  }
}

/* ---- the crop ---- */

struct grid {
  int n[3];
  size_t sx, sy; /* strides of y and z */
  size_t nv;
  double sp[3];  /* spacing, mm */
};

static size_t gidx(const struct grid *g, int x, int y, int z)
{
  return (size_t)x + g->sx * (size_t)y + g->sy * (size_t)z;
}

/* The 14 neighbour offsets of the Kuhn triangulation: +-e for e a non-zero 0/1 vector. */
static const int NB14[14][3] = {{1, 0, 0},  {0, 1, 0},  {0, 0, 1},  {1, 1, 0},   {1, 0, 1},   {0, 1, 1},   {1, 1, 1},
                                {-1, 0, 0}, {0, -1, 0}, {0, 0, -1}, {-1, -1, 0}, {-1, 0, -1}, {0, -1, -1}, {-1, -1, -1}};

/* Labels the 14-connected components of the voxels where b[v] == want (into lab, 1..n, 0
 * elsewhere; sizes into *size, n + 1 entries, caller frees). Returns n or TP_ENOMEM. */
static long components(const struct grid *g, const uint8_t *b, uint8_t want, int32_t *lab, long **size)
{
  size_t *stack = malloc(g->nv * sizeof *stack);
  long cap = 64, n = 0;
  long *sz = malloc((size_t)cap * sizeof *sz);
  if (!stack || !sz) {
    free(stack);
    free(sz);
    return TP_ENOMEM;
  }
  sz[0] = 0;
  memset(lab, 0, g->nv * sizeof *lab);
  for (size_t v0 = 0; v0 < g->nv; v0++) {
    if (b[v0] != want || lab[v0]) continue;
    if (++n >= cap) {
      long *t = realloc(sz, (size_t)(cap *= 2) * sizeof *sz);
      if (!t) {
        free(stack);
        free(sz);
        return TP_ENOMEM;
      }
      sz = t;
    }
    sz[n] = 0;
    size_t top = 0;
    stack[top++] = v0;
    lab[v0] = (int32_t)n;
    while (top) {
      size_t v = stack[--top];
      sz[n]++;
      int x = (int)(v % g->sx), y = (int)((v / g->sx) % (size_t)g->n[1]), z = (int)(v / g->sy);
      for (int k = 0; k < 14; k++) {
        int a = x + NB14[k][0], c = y + NB14[k][1], d = z + NB14[k][2];
        if (a < 0 || c < 0 || d < 0 || a >= g->n[0] || c >= g->n[1] || d >= g->n[2]) continue;
        size_t u = gidx(g, a, c, d);
        if (b[u] == want && !lab[u]) {
          lab[u] = (int32_t)n;
          stack[top++] = u;
        }
      }
    }
  }
  free(stack);
  *size = sz;
  return n;
}

/* ---- Euler characteristic of the Kuhn full subcomplex ---- */

/* Whether the voxel at (x,y,z) is in the set: b, with the voxels of piece pid in plab toggled
 * when toggle (pid > 0); outside the crop nothing is. */
struct chi_set {
  const struct grid *g;
  const uint8_t *b;
  const int32_t *plab;
  int32_t pid;
};

static int in_set(const struct chi_set *s, int x, int y, int z)
{
  const struct grid *g = s->g;
  if (x < 0 || y < 0 || z < 0 || x >= g->n[0] || y >= g->n[1] || z >= g->n[2]) return 0;
  size_t v = gidx(g, x, y, z);
  int in = s->b[v] != 0;
  if (s->pid > 0 && s->plab[v] == s->pid) in = !in;
  return in;
}

/* V - E + F - T over the simplices whose base corner (the chain's smallest) lies in the box
 * [lo, hi] (inclusive). A simplex based at v is v, v+A, v+B, ... for a chain A < B < ... of
 * non-zero 0/1 vectors (bit 0 x, bit 1 y, bit 2 z) ordered by inclusion: 7 edges, 12
 * triangles, 6 tetrahedra per vertex (1 - 7 + 12 - 6 = 0, the grid's own chi per cell). */
static long chi_box(const struct chi_set *s, const int lo[3], const int hi[3])
{
  long chi = 0;
  for (int z = lo[2]; z <= hi[2]; z++)
    for (int y = lo[1]; y <= hi[1]; y++)
      for (int x = lo[0]; x <= hi[0]; x++) {
        if (!in_set(s, x, y, z)) continue;
        int f[8];
        f[0] = 1;
        for (int a = 1; a < 8; a++) f[a] = in_set(s, x + (a & 1), y + ((a >> 1) & 1), z + ((a >> 2) & 1));
        long e = 0, t = 0, q = 0;
        for (int a = 1; a < 8; a++) e += f[a];
        for (int bb = 1; bb < 8; bb++) {
          if (!f[bb]) continue;
          for (int a = 1; a < 8; a++)
            if (a != bb && (a & bb) == a && f[a]) t++; /* A strictly inside B */
        }
        /* tetrahedra: the 6 chains e_i < e_i + e_j < (1,1,1) */
        if (f[7])
          for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
              if (i != j && f[1 << i] && f[(1 << i) | (1 << j)]) q++;
        chi += 1 - e + t - q;
      }
  return chi;
}

/* chi after toggling piece pid minus chi before: only simplices with a corner in the piece
 * change, and their base corners lie in the piece's box grown by one voxel towards the origin. */
static long chi_delta(const struct grid *g, const uint8_t *b, const int32_t *plab, int32_t pid, const int plo[3],
                      const int phi[3])
{
  int lo[3], hi[3];
  for (int a = 0; a < 3; a++) {
    lo[a] = plo[a] - 1;
    hi[a] = phi[a];
  }
  struct chi_set before = {g, b, plab, 0}, after = {g, b, plab, pid};
  return chi_box(&after, lo, hi) - chi_box(&before, lo, hi);
}

static long chi_all(const struct grid *g, const uint8_t *b)
{
  struct chi_set s = {g, b, NULL, 0};
  int lo[3] = {-1, -1, -1}, hi[3] = {g->n[0] - 1, g->n[1] - 1, g->n[2] - 1};
  return chi_box(&s, lo, hi);
}

/* ---- distance transform and morphology ---- */

/* One axis of the squared distance transform: f (n values, HUGE_VAL = no feature) to d, samples
 * s mm apart: d[q] = min_p f[p] + (s (q - p))^2 (Felzenszwalb-Huttenlocher, algorithm DT(f)). */
static void edt1(const double *f, int n, double s, double *d, int *v, double *zb)
{
  int k = -1;
  for (int q = 0; q < n; q++) {
    if (f[q] == HUGE_VAL) continue;
    double xq = q * s, sint = -HUGE_VAL;
    while (k >= 0) {
      double xv = v[k] * s;
      sint = ((f[q] + xq * xq) - (f[v[k]] + xv * xv)) / (2 * (xq - xv));
      if (sint <= zb[k]) k--;
      else break;
    }
    if (k < 0) sint = -HUGE_VAL;
    k++;
    v[k] = q;
    zb[k] = sint;
    zb[k + 1] = HUGE_VAL;
  }
  if (k < 0) {
    for (int q = 0; q < n; q++) d[q] = HUGE_VAL;
    return;
  }
  int j = 0;
  for (int q = 0; q < n; q++) {
    while (zb[j + 1] < q * s) j++;
    double dx = (q - v[j]) * s;
    d[q] = dx * dx + f[v[j]];
  }
}

/* d2[v] = squared mm distance from voxel v to the nearest voxel with b[v] == feat. */
static int edt(const struct grid *g, const uint8_t *b, uint8_t feat, double *d2)
{
  int nmax = g->n[0] > g->n[1] ? g->n[0] : g->n[1];
  if (g->n[2] > nmax) nmax = g->n[2];
  double *f = malloc((size_t)nmax * sizeof *f), *o = malloc((size_t)nmax * sizeof *o);
  double *zb = malloc((size_t)(nmax + 1) * sizeof *zb);
  int *v = malloc((size_t)nmax * sizeof *v);
  if (!f || !o || !zb || !v) {
    free(f);
    free(o);
    free(zb);
    free(v);
    return TP_ENOMEM;
  }
  for (size_t i = 0; i < g->nv; i++) d2[i] = b[i] == feat ? 0 : HUGE_VAL;
  size_t stride[3] = {1, g->sx, g->sy};
  for (int a = 0; a < 3; a++) {
    int b1 = (a + 1) % 3, b2 = (a + 2) % 3;
    for (int j = 0; j < g->n[b2]; j++)
      for (int i = 0; i < g->n[b1]; i++) {
        size_t base = stride[b1] * (size_t)i + stride[b2] * (size_t)j;
        for (int q = 0; q < g->n[a]; q++) f[q] = d2[base + stride[a] * (size_t)q];
        edt1(f, g->n[a], g->sp[a], o, v, zb);
        for (int q = 0; q < g->n[a]; q++) d2[base + stride[a] * (size_t)q] = o[q];
      }
  }
  free(f);
  free(o);
  free(zb);
  free(v);
  return 0;
}

/* out = b dilated by the ball of radius r mm (feature 1) or eroded (feature 0: the voxels whose
 * distance to the background exceeds r). */
static int dilate(const struct grid *g, const uint8_t *b, double r, uint8_t *out, double *d2)
{
  int rc = edt(g, b, 1, d2);
  for (size_t i = 0; !rc && i < g->nv; i++) out[i] = d2[i] <= r * r;
  return rc;
}

static int erode(const struct grid *g, const uint8_t *b, double r, uint8_t *out, double *d2)
{
  int rc = edt(g, b, 0, d2);
  for (size_t i = 0; !rc && i < g->nv; i++) out[i] = d2[i] > r * r;
  return rc;
}

/* ---- the passes ---- */

struct work {
  struct grid g;
  uint8_t *b, *t, *u;  /* the mask; scratch */
  int32_t *lab, *lab2; /* component / piece labels */
  double *d2;
  double vox_mm3;
  int glo[3], ghi[3]; /* the input grid in crop coordinates (the margin may stick out of it) */
};

static int in_grid(const struct work *w, size_t v)
{
  int x = (int)(v % w->g.sx), y = (int)((v / w->g.sx) % (size_t)w->g.n[1]), z = (int)(v / w->g.sy);
  return x >= w->glo[0] && y >= w->glo[1] && z >= w->glo[2] && x <= w->ghi[0] && y <= w->ghi[1] && z <= w->ghi[2];
}

/* Removes the components below min_mm3; returns how many (voxels into *vox) or TP_ENOMEM. */
static long remove_small(struct work *w, double min_mm3, long *vox)
{
  long *sz = NULL;
  long n = components(&w->g, w->b, 1, w->lab, &sz);
  if (n < 0) return n;
  long removed = 0;
  for (size_t i = 0; i < w->g.nv; i++)
    if (w->lab[i] && sz[w->lab[i]] * w->vox_mm3 < min_mm3) {
      w->b[i] = 0;
      (*vox)++;
    }
  for (long c = 1; c <= n; c++) removed += sz[c] * w->vox_mm3 < min_mm3;
  free(sz);
  return removed;
}

/* Background components not touching the crop's border: count (and fill when fill). */
static long cavities(struct work *w, int fill, long *vox)
{
  long *sz = NULL;
  long n = components(&w->g, w->b, 0, w->lab, &sz);
  if (n < 0) return n;
  uint8_t *outer = calloc((size_t)n + 1, 1);
  if (!outer) {
    free(sz);
    return TP_ENOMEM;
  }
  const struct grid *g = &w->g;
  for (int z = 0; z < g->n[2]; z++)
    for (int y = 0; y < g->n[1]; y++)
      for (int x = 0; x < g->n[0]; x++) {
        if (x && y && z && x < g->n[0] - 1 && y < g->n[1] - 1 && z < g->n[2] - 1) {
          x = g->n[0] - 2; /* interior of the row: skip to its last voxel */
          continue;
        }
        outer[w->lab[gidx(g, x, y, z)]] = 1;
      }
  long nc = 0;
  for (long c = 1; c <= n; c++) nc += !outer[c];
  if (fill)
    for (size_t i = 0; i < g->nv; i++)
      if (w->lab[i] && !outer[w->lab[i]]) {
        w->b[i] = 1;
        (*vox)++;
      }
  free(outer);
  free(sz);
  return nc;
}

/* Boxes of the pieces 1..n of plab. */
static int piece_boxes(const struct grid *g, const int32_t *plab, long n, int (**box)[6])
{
  int(*bx)[6] = malloc(((size_t)n + 1) * sizeof *bx);
  if (!bx) return TP_ENOMEM;
  for (long c = 0; c <= n; c++) {
    bx[c][0] = bx[c][1] = bx[c][2] = INT32_MAX;
    bx[c][3] = bx[c][4] = bx[c][5] = -1;
  }
  for (int z = 0; z < g->n[2]; z++)
    for (int y = 0; y < g->n[1]; y++)
      for (int x = 0; x < g->n[0]; x++) {
        int32_t p = plab[gidx(g, x, y, z)];
        if (!p) continue;
        int c[3] = {x, y, z};
        for (int a = 0; a < 3; a++) {
          if (c[a] < bx[p][a]) bx[p][a] = c[a];
          if (c[a] > bx[p][3 + a]) bx[p][3 + a] = c[a];
        }
      }
  *box = bx;
  return 0;
}

/* Closing: the pieces of close(b) \ b, each added when it raises chi and is small enough. */
static int close_pass(struct work *w, const struct clean_opts *o, struct clean_report *r)
{
  const struct grid *g = &w->g;
  int rc;
  if ((rc = dilate(g, w->b, o->close_mm, w->t, w->d2))) return rc;
  if ((rc = erode(g, w->t, o->close_mm, w->u, w->d2))) return rc;
  /* never beyond the input's grid: the mask's edge there is the scan's, not the anatomy's */
  for (size_t i = 0; i < g->nv; i++) w->t[i] = w->u[i] && !w->b[i] && in_grid(w, i);
  long *sz = NULL;
  long n = components(g, w->t, 1, w->lab2, &sz);
  if (n < 0) return (int)n;
  int(*box)[6] = NULL;
  if ((rc = piece_boxes(g, w->lab2, n, &box))) {
    free(sz);
    return rc;
  }
  uint8_t *take = calloc((size_t)n + 1, 1);
  if (!take) rc = TP_ENOMEM;
  for (long p = 1; !rc && p <= n; p++) {
    if (sz[p] * w->vox_mm3 > o->max_piece_mm3) continue;
    if (chi_delta(g, w->b, w->lab2, (int32_t)p, box[p], box[p] + 3) <= 0) continue;
    /* added now, so that the next piece is judged against the mask with it */
    for (int z = box[p][2]; z <= box[p][5]; z++)
      for (int y = box[p][1]; y <= box[p][4]; y++)
        for (int x = box[p][0]; x <= box[p][3]; x++) {
          size_t v = gidx(g, x, y, z);
          if (w->lab2[v] == p) w->b[v] = 1;
        }
    take[p] = 1;
    r->closed_pieces++;
    r->closed_voxels += sz[p];
  }
  free(take);
  free(box);
  free(sz);
  return rc;
}

static long uf_find(long *p, long x)
{
  while (p[x] != x) x = p[x] = p[p[x]];
  return x;
}

struct piece {
  long id, size;
};

static int piece_desc(const void *a, const void *b)
{
  const struct piece *x = a, *y = b;
  if (x->size != y->size) return x->size < y->size ? 1 : -1;
  return x->id < y->id ? -1 : x->id > y->id;
}

/* Opening: the pieces of b \ open(b). The core (open(b)) is labelled; a piece touching one core
 * part, or two parts already joined through kept pieces, is cut when that raises chi and it is
 * small enough; every other piece is kept and joins the parts it touches (largest first). */
static int open_pass(struct work *w, const struct clean_opts *o, struct clean_report *r)
{
  const struct grid *g = &w->g;
  int rc;
  if ((rc = erode(g, w->b, o->open_mm, w->t, w->d2))) return rc;
  if ((rc = dilate(g, w->t, o->open_mm, w->u, w->d2))) return rc;
  /* u: the core; t: the pieces */
  for (size_t i = 0; i < g->nv; i++) {
    w->u[i] = w->u[i] && w->b[i];
    w->t[i] = w->b[i] && !w->u[i];
  }
  long *csz = NULL, *psz = NULL;
  long nc = components(g, w->u, 1, w->lab, &csz);
  if (nc < 0) return (int)nc;
  long np = components(g, w->t, 1, w->lab2, &psz);
  if (np < 0) {
    free(csz);
    return (int)np;
  }
  int(*box)[6] = NULL;
  long *par = malloc(((size_t)nc + 1) * sizeof *par);
  struct piece *order = malloc(((size_t)np + 1) * sizeof *order);
  long *touch = NULL;
  size_t ntouch = 0, cap = 0;
  rc = !par || !order ? TP_ENOMEM : piece_boxes(g, w->lab2, np, &box);
  for (long c = 0; !rc && c <= nc; c++) par[c] = c;
  for (long p = 1; !rc && p <= np; p++) order[p - 1] = (struct piece){p, psz[p]};
  if (!rc) qsort(order, (size_t)np, sizeof *order, piece_desc);
  for (long k = 0; !rc && k < np; k++) {
    long p = order[k].id;
    /* the core parts the piece touches */
    ntouch = 0;
    for (int z = box[p][2]; !rc && z <= box[p][5]; z++)
      for (int y = box[p][1]; !rc && y <= box[p][4]; y++)
        for (int x = box[p][0]; !rc && x <= box[p][3]; x++) {
          if (w->lab2[gidx(g, x, y, z)] != p) continue;
          for (int q = 0; q < 14; q++) {
            int a = x + NB14[q][0], b2 = y + NB14[q][1], d = z + NB14[q][2];
            if (a < 0 || b2 < 0 || d < 0 || a >= g->n[0] || b2 >= g->n[1] || d >= g->n[2]) continue;
            long c = w->lab[gidx(g, a, b2, d)];
            if (!c) continue;
            size_t i;
            for (i = 0; i < ntouch && touch[i] != c; i++) {}
            if (i < ntouch) continue;
            if (ntouch == cap) {
              long *t2 = realloc(touch, (cap = cap ? 2 * cap : 16) * sizeof *touch);
              if (!t2) {
                rc = TP_ENOMEM;
                break;
              }
              touch = t2;
            }
            touch[ntouch++] = c;
          }
        }
    if (rc) break;
    int joined = 1; /* every part it touches already in one set */
    for (size_t i = 1; i < ntouch; i++) joined &= uf_find(par, touch[i]) == uf_find(par, touch[0]);
    int cut = ntouch > 0 && joined && order[k].size * w->vox_mm3 <= o->max_piece_mm3 &&
              chi_delta(g, w->b, w->lab2, (int32_t)p, box[p], box[p] + 3) > 0;
    if (!cut) {
      for (size_t i = 1; i < ntouch; i++) par[uf_find(par, touch[i])] = uf_find(par, touch[0]);
      continue;
    }
    for (int z = box[p][2]; z <= box[p][5]; z++)
      for (int y = box[p][1]; y <= box[p][4]; y++)
        for (int x = box[p][0]; x <= box[p][3]; x++) {
          size_t v = gidx(g, x, y, z);
          if (w->lab2[v] == p) w->b[v] = 0;
        }
    r->opened_pieces++;
    r->opened_voxels += order[k].size;
  }
  free(touch);
  free(order);
  free(par);
  free(box);
  free(psz);
  free(csz);
  return rc;
}

/* components, cavities and genus of w->b (lab overwritten) */
static int topology(struct work *w, int *comp, int *cav, int *genus)
{
  long *sz = NULL, none = 0;
  long n = components(&w->g, w->b, 1, w->lab, &sz);
  if (n < 0) return (int)n;
  free(sz);
  long c = cavities(w, 0, &none);
  if (c < 0) return (int)c;
  *comp = (int)n;
  *cav = (int)c;
  *genus = (int)(n + c - chi_all(&w->g, w->b));
  return 0;
}

static void work_free(struct work *w)
{
  free(w->b);
  free(w->t);
  free(w->u);
  free(w->lab);
  free(w->lab2);
  free(w->d2);
}

/* The crop of m's label grown by margin voxels, as the 0/1 array of w; lo its origin in m. */
static int work_init(struct work *w, const struct mask *m, int label, const int margin[3], int lo[3], int full)
{
  memset(w, 0, sizeof *w);
  int hi[3];
  if (label < 0 || label > 255) return TP_EINVAL;
  /* the label's box */
  int blo[3] = {m->dim[0], m->dim[1], m->dim[2]}, bhi[3] = {-1, -1, -1};
  for (int z = 0; z < m->dim[2]; z++)
    for (int y = 0; y < m->dim[1]; y++) {
      const uint8_t *row = m->data + (size_t)m->dim[0] * ((size_t)y + (size_t)m->dim[1] * z);
      for (int x = 0; x < m->dim[0]; x++)
        if (label ? row[x] == label : row[x] != 0) {
          int c[3] = {x, y, z};
          for (int a = 0; a < 3; a++) {
            if (c[a] < blo[a]) blo[a] = c[a];
            if (c[a] > bhi[a]) bhi[a] = c[a];
          }
        }
    }
  if (bhi[0] < 0) return TP_EEMPTY;
  for (int a = 0; a < 3; a++) {
    lo[a] = blo[a] - margin[a];
    hi[a] = bhi[a] + margin[a];
    w->g.n[a] = hi[a] - lo[a] + 1;
    w->glo[a] = -lo[a];
    w->ghi[a] = m->dim[a] - 1 - lo[a];
  }
  vol_spacing(m->ijk_to_lps, w->g.sp);
  w->vox_mm3 = w->g.sp[0] * w->g.sp[1] * w->g.sp[2];
  w->g.sx = (size_t)w->g.n[0];
  w->g.sy = w->g.sx * (size_t)w->g.n[1];
  w->g.nv = w->g.sy * (size_t)w->g.n[2];
  size_t nv = w->g.nv;
  w->b = calloc(nv, 1);
  w->lab = malloc(nv * sizeof *w->lab);
  if (full) {
    w->t = malloc(nv);
    w->u = malloc(nv);
    w->lab2 = malloc(nv * sizeof *w->lab2);
    w->d2 = malloc(nv * sizeof *w->d2);
  }
  if (!w->b || !w->lab || (full && (!w->t || !w->u || !w->lab2 || !w->d2))) return TP_ENOMEM;
  for (int z = 0; z < w->g.n[2]; z++)
    for (int y = 0; y < w->g.n[1]; y++)
      for (int x = 0; x < w->g.n[0]; x++) {
        int X = x + lo[0], Y = y + lo[1], Z = z + lo[2];
        if (X < 0 || Y < 0 || Z < 0 || X >= m->dim[0] || Y >= m->dim[1] || Z >= m->dim[2]) continue;
        uint8_t l = m->data[(size_t)X + (size_t)m->dim[0] * ((size_t)Y + (size_t)m->dim[1] * Z)];
        w->b[gidx(&w->g, x, y, z)] = label ? l == label : l != 0;
      }
  return 0;
}

int clean_topology(const struct mask *m, int label, int *components_out, int *cavities_out, int *genus)
{
  struct work w;
  int lo[3], margin[3] = {2, 2, 2};
  int rc = work_init(&w, m, label, margin, lo, 0);
  if (!rc) rc = topology(&w, components_out, cavities_out, genus);
  work_free(&w);
  return rc;
}

int clean_mask(const struct mask *in, int label, const struct clean_opts *o, struct mask *out,
               struct clean_report *r, char *err, size_t errlen)
{
  struct work w;
  int rc, lo[3], margin[3];
  double t0 = clock_now();
  memset(r, 0, sizeof *r);
  memset(out, 0, sizeof *out);
  memset(&w, 0, sizeof w);
  if (label < 0 || label > 255) return tp_fail(err, errlen, TP_EINVAL, "label %d out of 0..255", label);
  if (!(o->min_component_mm3 >= 0) || !(o->close_mm >= 0) || !(o->open_mm >= 0) || !(o->max_piece_mm3 >= 0))
    return tp_fail(err, errlen, TP_EINVAL, "cleaning thresholds must be >= 0");
  double sp[3];
  vol_spacing(in->ijk_to_lps, sp);
  double reach = fmax(o->close_mm, o->open_mm);
  for (int a = 0; a < 3; a++) margin[a] = (int)ceil(reach / sp[a]) + 2;
  if ((rc = work_init(&w, in, label, margin, lo, 1))) {
    work_free(&w);
    if (rc == TP_EEMPTY) return tp_fail(err, errlen, rc, "no voxel has label %d", label);
    return tp_fail(err, errlen, rc, "out of memory");
  }
  r->ran = 1;
  r->used = *o;
  for (size_t i = 0; i < w.g.nv; i++) r->voxels_before += w.b[i];
  if ((rc = topology(&w, &r->components_before, &r->cavities_before, &r->genus_before))) goto fail;
  long n;
  if (o->min_component_mm3 > 0) {
    if ((n = remove_small(&w, o->min_component_mm3, &r->small_voxels)) < 0) goto nomem;
    r->small_removed += (int)n;
  }
  if (o->fill_cavities && cavities(&w, 1, &r->cavity_voxels) < 0) goto nomem;
  /* radii from one voxel up to the profile's: a tunnel a small closing plugs is plugged by a
   * small piece, before a larger radius merges it with its surroundings into a piece too large
   * (or one that also bridges, so chi falls) and lost with them; the same for the opening */
  double step = fmin(sp[0], fmin(sp[1], sp[2]));
  for (double rad = fmin(step, o->close_mm); o->close_mm > 0; rad = fmin(rad + step, o->close_mm)) {
    struct clean_opts oc = *o;
    oc.close_mm = rad;
    if ((rc = close_pass(&w, &oc, r))) goto fail;
    if (rad >= o->close_mm) break;
  }
  for (double rad = fmin(step, o->open_mm); o->open_mm > 0; rad = fmin(rad + step, o->open_mm)) {
    struct clean_opts oo = *o;
    oo.open_mm = rad;
    if ((rc = open_pass(&w, &oo, r))) goto fail;
    if (rad >= o->open_mm) break;
  }
  if (o->fill_cavities && cavities(&w, 1, &r->cavity_voxels) < 0) goto nomem;
  if (o->min_component_mm3 > 0) {
    if ((n = remove_small(&w, o->min_component_mm3, &r->small_voxels)) < 0) goto nomem;
    r->small_removed += (int)n;
  }
  if ((rc = topology(&w, &r->components_after, &r->cavities_after, &r->genus_after))) goto fail;
  for (size_t i = 0; i < w.g.nv; i++) r->voxels_after += w.b[i];
  if (!r->voxels_after) {
    rc = tp_fail(err, errlen, TP_EEMPTY, "cleaning removed every voxel of label %d (the smallest component kept is "
                 "%g mm^3)", label, o->min_component_mm3);
    goto out;
  }
  /* regions: the components (w.lab from topology) by decreasing size, 1 the largest */
  {
    long *sz = NULL;
    long nc = components(&w.g, w.b, 1, w.lab, &sz);
    if (nc < 0) goto nomem;
    struct piece *ord = malloc((size_t)nc * sizeof *ord);
    uint8_t *rid = malloc((size_t)nc + 1);
    if (!ord || !rid) {
      free(ord);
      free(rid);
      free(sz);
      goto nomem;
    }
    for (long c = 1; c <= nc; c++) ord[c - 1] = (struct piece){c, sz[c]};
    qsort(ord, (size_t)nc, sizeof *ord, piece_desc);
    rid[0] = 0;
    for (long k = 0; k < nc; k++) rid[ord[k].id] = (uint8_t)(k < 255 ? k + 1 : 255);
    r->regions = nc < 255 ? (int)nc : 255;
    r->regions_merged = nc > 255 ? (int)(nc - 254) : 0;
    if ((rc = mask_alloc(out, in->dim))) {
      free(ord);
      free(rid);
      free(sz);
      goto nomem;
    }
    vol_mat_copy(out->ijk_to_lps, in->ijk_to_lps);
    for (int z = 0; z < w.g.n[2]; z++)
      for (int y = 0; y < w.g.n[1]; y++)
        for (int x = 0; x < w.g.n[0]; x++) {
          int X = x + lo[0], Y = y + lo[1], Z = z + lo[2];
          int32_t c = w.lab[gidx(&w.g, x, y, z)];
          if (!c) continue; /* the margin beyond the grid is background by construction */
          out->data[(size_t)X + (size_t)in->dim[0] * ((size_t)Y + (size_t)in->dim[1] * Z)] = rid[c];
        }
    free(ord);
    free(rid);
    free(sz);
  }
  r->seconds = clock_now() - t0;
  work_free(&w);
  return 0;
nomem:
  rc = TP_ENOMEM;
fail:
  tp_fail(err, errlen, rc, "mask cleaning: %s", tp_strerror(rc));
out:
  mask_free(out);
  work_free(&w);
  return rc;
}
