/* tetmesh: freeing a tetrahedral mesh, its validity checks, its boundary surface and its quality
 * figures (see tetmesh.h). The checks are what every mesh the suite makes must pass, and what
 * `meshinfo` prints.
 *
 * DESIGN. All face relations come from one sort of the 4*nt outward faces by their sorted vertex
 * triple; each carries the parity of the permutation that sorts it, so two tetrahedra sharing a
 * face properly have opposite parities. Boundary faces (groups of one) are then checked as a
 * closed oriented surface by sorting their directed edges. Orientation uses the exact orient3d;
 * angles and ratios are floating point (geom.h), as they only report quality. */
#include "tetmesh.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "geom.h"
#include "pred.h"
#include "surf.h"
#include "tp_err.h"

const double tetmesh_re_edges[TETMESH_RE_BINS] = {0.7,   0.8, 0.9, 1.0,     1.2,
                                                  1.414, 2.0, 5.0, HUGE_VAL};

void tetmesh_free(struct tetmesh *m)
{
  if (!m) return;
  free(m->xyz);
  free(m->tet);
  free(m->region);
  free(m->boundary);
  memset(m, 0, sizeof *m);
}

/* Outward faces of positive tet (a,b,c,d): the normal by the right-hand rule points away from
 * the fourth vertex. */
static const int FACE[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};

struct face {
  int v[3];    /* sorted */
  uint32_t tf; /* tetrahedron << 3 | parity << 2 | local face 0..3 */
};
#define FT(x) ((int)((x).tf >> 3))
#define FF(x) ((int)((x).tf & 7))

static inline int face_less(const struct face *p, const struct face *q)
{
  if (p->v[0] != q->v[0]) return p->v[0] < q->v[0];
  if (p->v[1] != q->v[1]) return p->v[1] < q->v[1];
  if (p->v[2] != q->v[2]) return p->v[2] < q->v[2];
  return p->tf < q->tf;
}

/* In-place sort of the faces (qsort would take a second array of the same size, 64 bytes per
 * tetrahedron more at the peak): quicksort on the median of three, the smaller side first by
 * recursion (depth <= log2 n) and the larger by the loop, insertion sort below 16. */
static void face_sort(struct face *a, size_t n)
{
  while (n > 16) {
    struct face t, *m = a + n / 2, *z = a + n - 1;
    if (face_less(m, a)) t = *m, *m = *a, *a = t;
    if (face_less(z, m)) {
      t = *z, *z = *m, *m = t;
      if (face_less(m, a)) t = *m, *m = *a, *a = t;
    }
    struct face piv = *m;
    size_t i = 0, j = n - 1;
    for (;;) { /* Hoare partition: a[0..j] <= piv <= a[j+1..n) */
      while (face_less(&a[i], &piv))
        i++;
      while (face_less(&piv, &a[j]))
        j--;
      if (i >= j) break;
      t = a[i], a[i] = a[j], a[j] = t;
      i++;
      j--;
    }
    size_t nl = j + 1;
    if (nl < n - nl) {
      face_sort(a, nl);
      a += nl;
      n -= nl;
    } else {
      face_sort(a + nl, n - nl);
      n = nl;
    }
  }
  for (size_t i = 1; i < n; i++) {
    struct face x = a[i];
    size_t j = i;
    for (; j > 0 && face_less(&x, &a[j - 1]); j--)
      a[j] = a[j - 1];
    a[j] = x;
  }
}

/* sorts three ints; returns the permutation parity (0 even, 1 odd) */
static int sort3(int v[3])
{
  int par = 0, t;
  if (v[0] > v[1]) t = v[0], v[0] = v[1], v[1] = t, par ^= 1;
  if (v[1] > v[2]) t = v[1], v[1] = v[2], v[2] = t, par ^= 1;
  if (v[0] > v[1]) t = v[0], v[0] = v[1], v[1] = t, par ^= 1;
  return par;
}

/* All 4*nt faces, sorted; NULL when out of memory. */
static struct face *sorted_faces(const struct tetmesh *m)
{
  size_t nf = 4 * (size_t)m->nt;
  if (m->nt >= (1 << 28)) return NULL; /* the tetrahedron index must fit in 29 bits */
  struct face *fs = malloc((nf + 1) * sizeof *fs);
  if (!fs) return NULL;
  for (size_t t = 0; t < (size_t)m->nt; t++)
    for (int f = 0; f < 4; f++) {
      struct face *x = &fs[4 * t + (size_t)f];
      for (int k = 0; k < 3; k++)
        x->v[k] = m->tet[4 * t + (size_t)FACE[f][k]];
      x->tf = (uint32_t)t << 3 | (uint32_t)(sort3(x->v) << 2) | (uint32_t)f;
    }
  face_sort(fs, nf);
  return fs;
}

static int same_key(const struct face *a, const struct face *b)
{
  return a->v[0] == b->v[0] && a->v[1] == b->v[1] && a->v[2] == b->v[2];
}

static int uf_root(int *p, int x)
{
  while (p[x] != x) x = p[x] = p[p[x]];
  return x;
}

int tetmesh_regions(struct tetmesh *m, const uint8_t *lab, const int dim[3], const double lps_to_ijk[4][4],
                    int *nparts)
{
  size_t nf = 4 * (size_t)m->nt;
  struct face *fs = sorted_faces(m);
  int *par = malloc(((size_t)m->nt + 1) * sizeof *par);
  int *part = malloc(((size_t)m->nt + 1) * sizeof *part);
  long *votes = NULL;
  int rc = TP_ENOMEM;
  if (!fs || !par || !part) goto out;
  for (int t = 0; t < m->nt; t++) par[t] = t;
  for (size_t i = 0; i + 1 < nf; i++)
    if (same_key(&fs[i], &fs[i + 1])) {
      int a = uf_root(par, FT(fs[i])), b = uf_root(par, FT(fs[i + 1]));
      if (a != b) par[a] = b;
    }
  free(fs);
  fs = NULL;
  int np = 0;
  for (int t = 0; t < m->nt; t++) part[t] = -1;
  for (int t = 0; t < m->nt; t++) {
    int r = uf_root(par, t);
    if (part[r] < 0) part[r] = np++;
  }
  votes = calloc((size_t)(np ? np : 1) * 256, sizeof *votes);
  if (!votes) goto out;
  for (int t = 0; t < m->nt; t++) {
    double c[3] = {0, 0, 0}, ijk[3];
    for (int k = 0; k < 4; k++)
      for (int a = 0; a < 3; a++) c[a] += 0.25 * m->xyz[3 * (size_t)m->tet[4 * (size_t)t + k] + a];
    for (int a = 0; a < 3; a++)
      ijk[a] = lps_to_ijk[a][0] * c[0] + lps_to_ijk[a][1] * c[1] + lps_to_ijk[a][2] * c[2] + lps_to_ijk[a][3];
    long i = lround(ijk[0]), j = lround(ijk[1]), k = lround(ijk[2]);
    if (i < 0 || j < 0 || k < 0 || i >= dim[0] || j >= dim[1] || k >= dim[2]) continue;
    uint8_t l = lab[(size_t)i + (size_t)dim[0] * ((size_t)j + (size_t)dim[1] * (size_t)k)];
    if (l) votes[256 * (size_t)part[uf_root(par, t)] + l]++;
  }
  for (int t = 0; t < m->nt; t++) {
    const long *v = votes + 256 * (size_t)part[uf_root(par, t)];
    int best = 0;
    for (int l = 1; l < 256; l++)
      if (v[l] > v[best]) best = l; /* v[0] stays 0: label 0 never votes */
    m->region[t] = best;
  }
  if (nparts) *nparts = np;
  rc = 0;
out:
  free(votes);
  free(part);
  free(par);
  free(fs);
  return rc;
}

int tetmesh_boundary(const struct tetmesh *m, struct surface *out)
{
  memset(out, 0, sizeof *out);
  size_t nf = 4 * (size_t)m->nt, nb = 0;
  struct face *fs = sorted_faces(m);
  int *map = malloc(((size_t)m->nv + 1) * sizeof *map);
  int rc = 0;
  if (!fs || !map) {
    rc = TP_ENOMEM;
    goto fail;
  }
  for (size_t i = 0; i < nf;) {
    size_t j = i;
    while (j < nf && same_key(&fs[i], &fs[j]))
      j++;
    if (j - i > 2) {
      rc = TP_EMESH;
      goto fail;
    }
    if (j - i == 1) fs[nb++] = fs[i];
    i = j;
  }
  out->tri = malloc((3 * nb + 1) * sizeof(int));
  if (!out->tri) {
    rc = TP_ENOMEM;
    goto fail;
  }
  for (int v = 0; v < m->nv; v++)
    map[v] = 0;
  for (size_t i = 0; i < nb; i++) {
    const int *tv = m->tet + 4 * (size_t)FT(fs[i]);
    const int *fv = FACE[FF(fs[i]) & 3];
    for (int k = 0; k < 3; k++) {
      out->tri[3 * i + (size_t)k] = tv[fv[k]];
      map[tv[fv[k]]] = 1;
    }
  }
  int nv = 0;
  for (int v = 0; v < m->nv; v++)
    map[v] = map[v] ? nv++ : -1;
  out->xyz = malloc((3 * (size_t)nv + 1) * sizeof(double));
  if (!out->xyz) {
    rc = TP_ENOMEM;
    goto fail;
  }
  for (int v = 0; v < m->nv; v++)
    if (map[v] >= 0)
      memcpy(out->xyz + 3 * (size_t)map[v], m->xyz + 3 * (size_t)v, 3 * sizeof(double));
  for (size_t i = 0; i < 3 * nb; i++)
    out->tri[i] = map[out->tri[i]];
  out->nv = nv;
  out->nt = (int)nb;
  free(fs);
  free(map);
  return 0;
fail:
  free(fs);
  free(map);
  surface_free(out);
  return rc;
}

struct dedge {
  int a, b; /* undirected key a < b */
  int dir;  /* 1 when the edge runs a -> b */
};

static int dedge_cmp(const void *x, const void *y)
{
  const struct dedge *p = x, *q = y;
  if (p->a != q->a) return p->a < q->a ? -1 : 1;
  if (p->b != q->b) return p->b < q->b ? -1 : 1;
  return (p->dir > q->dir) - (p->dir < q->dir);
}

void tetmesh_min_dihedrals(const struct tetmesh *m, double *out)
{
  for (size_t t = 0; t < (size_t)m->nt; t++) {
    const int *v = m->tet + 4 * t;
    out[t] = geom_tet_min_dihedral(m->xyz + 3 * (size_t)v[0], m->xyz + 3 * (size_t)v[1],
                                   m->xyz + 3 * (size_t)v[2], m->xyz + 3 * (size_t)v[3], NULL);
  }
}

/* Per tetrahedron: indices valid and distinct, positive orientation (exact), volume, dihedral
 * angle and radius-edge histograms; used[v] set for every vertex of a valid tetrahedron. */
static void measure_tets(const struct tetmesh *m, struct tetmesh_report *r, uint8_t *used)
{
  size_t nt = (size_t)m->nt;
  for (size_t t = 0; t < nt; t++) {
    const int *v = m->tet + 4 * t;
    int bad = 0;
    for (int k = 0; k < 4; k++) {
      if (v[k] < 0 || v[k] >= m->nv) bad = 1;
      for (int j = 0; j < k; j++)
        if (v[j] == v[k]) bad = 1;
    }
    if (bad) {
      r->bad_index++;
      continue;
    }
    for (int k = 0; k < 4; k++)
      used[v[k]] = 1;
    const double *a = m->xyz + 3 * (size_t)v[0], *b = m->xyz + 3 * (size_t)v[1],
                 *c = m->xyz + 3 * (size_t)v[2], *d = m->xyz + 3 * (size_t)v[3];
    if (!(pred_orient3d(a, b, c, d) > 0)) r->nonpositive++;
    r->volume += geom_tet_volume(a, b, c, d);
    double dh[6];
    geom_tet_dihedrals(a, b, c, d, dh);
    for (int k = 0; k < 6; k++) {
      if (dh[k] < r->min_dihedral) r->min_dihedral = dh[k];
      if (dh[k] > r->max_dihedral) r->max_dihedral = dh[k];
      int bin = (int)(dh[k] / 10.0);
      if (bin < 0) bin = 0;
      if (bin >= TETMESH_DIH_BINS) bin = TETMESH_DIH_BINS - 1;
      r->dihedral_hist[bin]++;
    }
    double re = geom_tet_radius_edge(a, b, c, d);
    if (re > r->max_radius_edge) r->max_radius_edge = re;
    int bin = 0;
    while (bin < TETMESH_RE_BINS - 1 && !(re < tetmesh_re_edges[bin]))
      bin++;
    r->radius_edge_hist[bin]++;
  }
  for (int v = 0; v < m->nv; v++)
    if (!used[v]) r->unused_vertices++;
}

/* Faces sorted by their vertices (fs, nf of them): in one tetrahedron a boundary face, in two
 * an interior one, else non-conforming; the boundary faces compacted to the front. Returns their
 * count. */
static size_t classify_faces(struct face *fs, size_t nf, struct tetmesh_report *r)
{
  size_t nb = 0;
  for (size_t i = 0; i < nf;) {
    size_t j = i;
    while (j < nf && same_key(&fs[i], &fs[j]))
      j++;
    if (j - i == 1) {
      r->boundary_faces++;
      fs[nb++] = fs[i]; /* compact the boundary faces to the front (i >= nb) */
    } else if (j - i == 2 && ((FF(fs[i]) >> 2) != (FF(fs[i + 1]) >> 2))) {
      r->interior_faces++;
    } else {
      r->nonconforming++;
    }
    i = j;
  }
  return nb;
}

/* The boundary faces fs[0..nb): closed and oriented (through its directed edges: each edge in
 * two faces, once each way), the volume they enclose; onb[v] set for their vertices. 0 or
 * TP_ENOMEM. */
static int check_boundary(const struct tetmesh *m, const struct face *fs, size_t nb, struct tetmesh_report *r,
                          uint8_t *onb)
{
  struct dedge *de = malloc((3 * nb + 1) * sizeof *de);
  if (!de) return TP_ENOMEM;
  double o[3] = {0, 0, 0};
  {
    double lo[3] = {DBL_MAX, DBL_MAX, DBL_MAX}, hi[3] = {-DBL_MAX, -DBL_MAX, -DBL_MAX};
    for (int v = 0; v < m->nv; v++)
      for (int k = 0; k < 3; k++) {
        lo[k] = fmin(lo[k], m->xyz[3 * (size_t)v + k]);
        hi[k] = fmax(hi[k], m->xyz[3 * (size_t)v + k]);
      }
    for (int k = 0; k < 3; k++)
      o[k] = 0.5 * (lo[k] + hi[k]);
  }
  double bv = 0;
  for (size_t i = 0; i < nb; i++) {
    const int *tv = m->tet + 4 * (size_t)FT(fs[i]);
    const int *fv = FACE[FF(fs[i]) & 3];
    int w[3] = {tv[fv[0]], tv[fv[1]], tv[fv[2]]};
    double p[3][3];
    for (int k = 0; k < 3; k++) {
      onb[w[k]] = 1;
      for (int q = 0; q < 3; q++)
        p[k][q] = m->xyz[3 * (size_t)w[k] + q] - o[q];
      int a = w[k], b = w[(k + 1) % 3];
      struct dedge e = {a < b ? a : b, a < b ? b : a, a < b};
      de[3 * i + (size_t)k] = e;
    }
    bv += p[0][0] * (p[1][1] * p[2][2] - p[1][2] * p[2][1]) +
          p[0][1] * (p[1][2] * p[2][0] - p[1][0] * p[2][2]) +
          p[0][2] * (p[1][0] * p[2][1] - p[1][1] * p[2][0]);
  }
  r->boundary_volume = bv / 6.0;
  qsort(de, 3 * nb, sizeof *de, dedge_cmp);
  for (size_t i = 0; i < 3 * nb;) {
    size_t j = i;
    while (j < 3 * nb && de[j].a == de[i].a && de[j].b == de[i].b)
      j++;
    if (j - i != 2 || de[i].dir == de[i + 1].dir) r->boundary_bad_edges++;
    i = j;
  }
  free(de);
  return 0;
}

int tetmesh_check(const struct tetmesh *m, struct tetmesh_report *r, char *err, size_t errlen)
{
  struct face *fs = NULL;
  uint8_t *onb = NULL, *used = NULL;
  int rc = 0;
  memset(r, 0, sizeof *r);
  r->min_dihedral = 180;
  if (err && errlen) err[0] = 0;
  size_t nt = (size_t)m->nt, nf = 4 * nt;
  if (m->nt <= 0 || m->nv <= 0) {
    return tp_fail(err, errlen, TP_EMESH, "empty mesh");
  }
  used = calloc((size_t)m->nv, 1);
  onb = calloc((size_t)m->nv, 1);
  if (!used || !onb) {
    rc = TP_ENOMEM;
    goto fail;
  }
  measure_tets(m, r, used);
  if (r->bad_index) {
    rc = tp_fail(err, errlen, TP_EMESH, "%ld tetrahedra with invalid or repeated vertex indices", r->bad_index);
    goto fail;
  }
  fs = sorted_faces(m);
  if (!fs) {
    rc = TP_ENOMEM;
    goto fail;
  }
  size_t nb = classify_faces(fs, nf, r);
  if ((rc = check_boundary(m, fs, nb, r, onb))) goto fail;
  if (m->boundary)
    for (int v = 0; v < m->nv; v++)
      if (used[v] && (m->boundary[v] != 0) != (onb[v] != 0)) r->boundary_flag_bad++;

  if (r->nonpositive)
    rc = tp_fail(err, errlen, TP_EMESH, "%ld tetrahedra are not positively oriented", r->nonpositive);
  else if (r->nonconforming)
    rc = tp_fail(err, errlen, TP_EMESH, "%ld faces are not conforming", r->nonconforming);
  else if (r->boundary_bad_edges)
    rc = tp_fail(err, errlen, TP_EMESH, "boundary is not a closed oriented surface (%ld bad edges)",
                 r->boundary_bad_edges);
  else if (r->boundary_flag_bad)
    rc = tp_fail(err, errlen, TP_EMESH, "%ld boundary flags disagree with the boundary faces",
                 r->boundary_flag_bad);
  else if (!(fabs(r->volume - r->boundary_volume) <= 1e-9 * fabs(r->volume)))
    rc = tp_fail(err, errlen, TP_EMESH, "volume %.17g differs from the boundary's %.17g", r->volume,
                 r->boundary_volume);

fail:
  if (rc == TP_ENOMEM) tp_fail(err, errlen, rc, "out of memory");
  free(fs);
  free(onb);
  free(used);
  return rc;
}
