/* mc: marching tetrahedra on the Kuhn triangulation of the padded voxel grid (see mc.h).
 *
 * DESIGN. Work is confined to the label's bounding box plus one grid point on each side (the
 * zero padding; outside the volume counts as background too). Positions are kept in doubled
 * index units (2 * grid point + edge direction), integers, so that the orientation of each
 * triangle is decided exactly; the affine map to LPS is applied once at the end. Each Kuhn edge
 * runs from a grid point p to p + d with d in {0,1}^3 \ {0}; its vertex id is cached per owning
 * grid point and direction for the two slabs of grid points a layer of cubes touches. */
#include "mc.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "surf.h"
#include "tp_err.h"

struct vbuf {
  int *pos; /* owned: 3 doubled-index coordinates per vertex */
  int n, cap;
};

struct tbuf {
  int *tri; /* owned */
  int n, cap;
};

static int vpush(struct vbuf *v, const int p[3])
{
  if (v->n == v->cap) {
    int cap = v->cap ? 2 * v->cap : 4096;
    if (cap > (1 << 28)) return TP_ENOMEM;
    int *q = realloc(v->pos, 3 * (size_t)cap * sizeof(int));
    if (!q) return TP_ENOMEM;
    v->pos = q;
    v->cap = cap;
  }
  memcpy(v->pos + 3 * (size_t)v->n, p, 3 * sizeof(int));
  v->n++;
  return 0;
}

static int tpush(struct tbuf *t, int a, int b, int c)
{
  if (t->n == t->cap) {
    int cap = t->cap ? 2 * t->cap : 8192;
    if (cap > (1 << 28)) return TP_ENOMEM;
    int *q = realloc(t->tri, 3 * (size_t)cap * sizeof(int));
    if (!q) return TP_ENOMEM;
    t->tri = q;
    t->cap = cap;
  }
  t->tri[3 * (size_t)t->n] = a;
  t->tri[3 * (size_t)t->n + 1] = b;
  t->tri[3 * (size_t)t->n + 2] = c;
  t->n++;
  return 0;
}

/* direction code of d in {0,1}^3 \ {0}: d0 + 2 d1 + 4 d2 - 1, 0..6 */
static int dcode(const int d[3])
{
  return d[0] + 2 * d[1] + 4 * d[2] - 1;
}

struct ctx {
  const struct mask *m;
  int label;
  int org[3]; /* global index of local grid point (0,0,0) */
  int n[3];   /* local grid points per axis */
  int *eid[2]; /* owned: vertex id per (point in slab, direction), -1 if none yet */
  struct vbuf v;
  struct tbuf t;
};

static int inside(const struct ctx *c, int x, int y, int z)
{
  int i = c->org[0] + x, j = c->org[1] + y, k = c->org[2] + z;
  const int *d = c->m->dim;
  if (i < 0 || j < 0 || k < 0 || i >= d[0] || j >= d[1] || k >= d[2]) return 0;
  uint8_t v = c->m->data[(size_t)i + (size_t)d[0] * ((size_t)j + (size_t)d[1] * k)];
  return c->label ? v == c->label : v != 0;
}

/* Vertex on the Kuhn edge between cube corners lo and hi (offsets, lo <= hi), cube at (x,y,z),
 * cube layer z (slab 0 = z, slab 1 = z+1). */
static int edge_vertex(struct ctx *c, int x, int y, const int lo[3], const int hi[3], int z)
{
  int d[3] = {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]};
  int px = x + lo[0], py = y + lo[1];
  int *slot = &c->eid[lo[2]][((size_t)px + (size_t)c->n[0] * py) * 7 + (size_t)dcode(d)];
  if (*slot < 0) {
    int p[3] = {2 * px + d[0], 2 * py + d[1], 2 * (z + lo[2]) + d[2]};
    if (vpush(&c->v, p)) return -1;
    *slot = c->v.n - 1;
  }
  return *slot;
}

static void vsub(const int *a, const int *b, long r[3])
{
  for (int k = 0; k < 3; k++) r[k] = (long)a[k] - b[k];
}

/* Emits triangle (a,b,c) oriented so that its normal points along dir (doubled units). */
static int emit(struct ctx *c, int a, int b, int t, const long dir[3])
{
  const int *pa = c->v.pos + 3 * (size_t)a, *pb = c->v.pos + 3 * (size_t)b,
            *pc = c->v.pos + 3 * (size_t)t;
  long u[3], w[3];
  vsub(pb, pa, u);
  vsub(pc, pa, w);
  long n[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
  long s = n[0] * dir[0] + n[1] * dir[1] + n[2] * dir[2];
  return s > 0 ? tpush(&c->t, a, b, t) : tpush(&c->t, a, t, b);
}

static const int PERM[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};

static int do_tet(struct ctx *c, int x, int y, int z, int o[4][3], const int in[4])
{
  int ni = in[0] + in[1] + in[2] + in[3];
  if (ni == 0 || ni == 4) return 0;
  int I[4], O[4], nI = 0, nO = 0;
  for (int k = 0; k < 4; k++) {
    if (in[k]) I[nI++] = k;
    else O[nO++] = k;
  }
  /* direction out of the label: outside corners' centroid minus inside corners' (x nI*nO) */
  long dir[3];
  for (int q = 0; q < 3; q++) {
    long so = 0, si = 0;
    for (int k = 0; k < nO; k++) so += o[O[k]][q];
    for (int k = 0; k < nI; k++) si += o[I[k]][q];
    dir[q] = so * nI - si * nO;
  }
  /* corners of a Kuhn tet form a chain: order each pair by coordinate sum */
#define EV(p, q)                                                                                   \
  (o[p][0] + o[p][1] + o[p][2] < o[q][0] + o[q][1] + o[q][2] ? edge_vertex(c, x, y, o[p], o[q], z) \
                                                             : edge_vertex(c, x, y, o[q], o[p], z))
  if (nI == 1 || nO == 1) {
    int apexv = nI == 1 ? I[0] : O[0];
    int oth[3], k2 = 0;
    for (int k = 0; k < 4; k++)
      if (k != apexv) oth[k2++] = k;
    int a = EV(apexv, oth[0]), b = EV(apexv, oth[1]), t = EV(apexv, oth[2]);
    if (a < 0 || b < 0 || t < 0) return TP_ENOMEM;
    return emit(c, a, b, t, dir);
  }
  /* two in (i0,i1), two out (o0,o1): quad i0o0, i0o1, i1o1, i1o0 */
  int q0 = EV(I[0], O[0]), q1 = EV(I[0], O[1]), q2 = EV(I[1], O[1]), q3 = EV(I[1], O[0]);
#undef EV
  if (q0 < 0 || q1 < 0 || q2 < 0 || q3 < 0) return TP_ENOMEM;
  long d02[3], d13[3];
  vsub(c->v.pos + 3 * (size_t)q0, c->v.pos + 3 * (size_t)q2, d02);
  vsub(c->v.pos + 3 * (size_t)q1, c->v.pos + 3 * (size_t)q3, d13);
  long l02 = d02[0] * d02[0] + d02[1] * d02[1] + d02[2] * d02[2];
  long l13 = d13[0] * d13[0] + d13[1] * d13[1] + d13[2] * d13[2];
  int rc;
  if (l02 <= l13) {
    if ((rc = emit(c, q0, q1, q2, dir))) return rc;
    return emit(c, q0, q2, q3, dir);
  }
  if ((rc = emit(c, q1, q2, q3, dir))) return rc;
  return emit(c, q1, q3, q0, dir);
}

int mc_extract(const struct mask *m, int label, struct surface *out, char *err, size_t errlen)
{
  struct ctx c;
  int rc = 0;
  memset(&c, 0, sizeof c);
  memset(out, 0, sizeof *out);
  if (label < 0 || label > 255) {
    return tp_fail(err, errlen, TP_EINVAL, "label %d out of 0..255", label);
  }
  c.m = m;
  c.label = label;
  /* bounding box of the label */
  int lo[3] = {m->dim[0], m->dim[1], m->dim[2]}, hi[3] = {-1, -1, -1};
  for (int k = 0; k < m->dim[2]; k++)
    for (int j = 0; j < m->dim[1]; j++) {
      const uint8_t *row = m->data + (size_t)m->dim[0] * ((size_t)j + (size_t)m->dim[1] * k);
      for (int i = 0; i < m->dim[0]; i++)
        if (label ? row[i] == label : row[i] != 0) {
          if (i < lo[0]) lo[0] = i;
          if (i > hi[0]) hi[0] = i;
          if (j < lo[1]) lo[1] = j;
          if (j > hi[1]) hi[1] = j;
          if (k < lo[2]) lo[2] = k;
          if (k > hi[2]) hi[2] = k;
        }
    }
  if (hi[0] < 0) {
    return tp_fail(err, errlen, TP_EEMPTY, "no voxel has label %d", label);
  }
  for (int a = 0; a < 3; a++) {
    c.org[a] = lo[a] - 1;
    c.n[a] = hi[a] - lo[a] + 3;
  }
  size_t slab = (size_t)c.n[0] * c.n[1] * 7;
  c.eid[0] = malloc(slab * sizeof(int));
  c.eid[1] = malloc(slab * sizeof(int));
  if (!c.eid[0] || !c.eid[1]) {
    rc = TP_ENOMEM;
    goto fail;
  }
  memset(c.eid[0], 0xff, slab * sizeof(int));
  memset(c.eid[1], 0xff, slab * sizeof(int));
  for (int z = 0; z + 1 < c.n[2]; z++) {
    for (int y = 0; y + 1 < c.n[1]; y++)
      for (int x = 0; x + 1 < c.n[0]; x++) {
        int in8[8], sum = 0;
        for (int b = 0; b < 8; b++) sum += in8[b] = inside(&c, x + (b & 1), y + (b >> 1 & 1), z + (b >> 2));
        if (sum == 0 || sum == 8) continue;
        for (int p = 0; p < 6; p++) {
          int o[4][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}, {1, 1, 1}}, in[4];
          o[1][PERM[p][0]] = 1;
          o[2][PERM[p][0]] = 1;
          o[2][PERM[p][1]] = 1;
          for (int k = 0; k < 4; k++) in[k] = in8[o[k][0] + 2 * o[k][1] + 4 * o[k][2]];
          if ((rc = do_tet(&c, x, y, z, o, in))) goto fail;
        }
      }
    int *t = c.eid[0];
    c.eid[0] = c.eid[1];
    c.eid[1] = t;
    memset(c.eid[1], 0xff, slab * sizeof(int));
  }
  out->xyz = malloc(3 * (size_t)c.v.n * sizeof(double) + 1);
  if (!out->xyz) {
    rc = TP_ENOMEM;
    goto fail;
  }
  const double(*A)[4] = m->ijk_to_lps;
  for (int i = 0; i < c.v.n; i++) {
    double p[3];
    for (int k = 0; k < 3; k++) p[k] = c.org[k] + 0.5 * c.v.pos[3 * (size_t)i + k];
    for (int r = 0; r < 3; r++)
      out->xyz[3 * (size_t)i + r] = A[r][0] * p[0] + A[r][1] * p[1] + A[r][2] * p[2] + A[r][3];
  }
  double det = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) -
               A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
               A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
  if (det < 0)
    for (int t = 0; t < c.t.n; t++) {
      int s = c.t.tri[3 * (size_t)t + 1];
      c.t.tri[3 * (size_t)t + 1] = c.t.tri[3 * (size_t)t + 2];
      c.t.tri[3 * (size_t)t + 2] = s;
    }
  out->nv = c.v.n;
  out->tri = c.t.tri;
  out->nt = c.t.n;
  c.t.tri = NULL;
  goto done;
fail:
  if (rc == TP_ENOMEM) tp_fail(err, errlen, rc, "out of memory");
  surface_free(out);
done:
  free(c.v.pos);
  free(c.t.tri);
  free(c.eid[0]);
  free(c.eid[1]);
  return rc;
}
