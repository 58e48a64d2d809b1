/* organ: one organ from one seed in a CT - region growing, the leak cut by a scale scan of
 * openings, LBF refinement in a band (see organ.h for the method and its reasoning). */
#include "organ.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "clock.h"
#include "tp_err.h"

#define FAR 1e30

void organ_params_default(struct organ_params *p)
{
  memset(p, 0, sizeof *p);
  rgrow_params_default(&p->rg);
  p->rg.adapt_radius_mm = 10.0;
  p->open_min_mm = 2.0;
  p->open_max_mm = 8.0;
  p->open_depth_frac = 0.33;
  p->open_step_mm = 0.25;
  p->leak_drop = 0.15;
  p->refine = 1;
  lbf_params_default(&p->lbf);
  p->band_mm = 5.0;
  p->win_lo = -160.0;
  p->win_hi = 240.0;
  p->grow_out = 0;
  p->pv_restore = 1;
  p->pv_margin_sd = 2.0;
  p->pv_add = 1;
  p->min_mean = -HUGE_VAL;
}

/* ---- the distance transform ---- */

/* 1-D lower envelope of the parabolas (x - x_q)^2 + f[q], x_q = q w (Felzenszwalb-Huttenlocher,
 * "Distance transforms of sampled functions", Theory of Computing 8, 2012, Algorithm 1) */
static void edt1(const double *f, int n, double w, double *d, int *v, double *z)
{
  int k = 0;
  v[0] = 0;
  z[0] = -HUGE_VAL;
  z[1] = HUGE_VAL;
  for (int q = 1; q < n; q++) {
    double xq = q * w, s;
    for (;;) { /* z[0] = -inf ends the loop at k = 0 */
      double xp = v[k] * w;
      s = ((f[q] + xq * xq) - (f[v[k]] + xp * xp)) / (2 * (xq - xp));
      if (s > z[k]) break;
      k--;
    }
    k++;
    v[k] = q;
    z[k] = s;
    z[k + 1] = HUGE_VAL;
  }
  k = 0;
  for (int q = 0; q < n; q++) {
    double x = q * w;
    while (z[k + 1] < x) k++;
    double dx = x - v[k] * w;
    d[q] = dx * dx + f[v[k]];
  }
}

int organ_edt2(const uint8_t *in, const int dim[3], const double sp[3], float *d2)
{
  size_t N = vol_nvox3(dim), stride[3] = {1, (size_t)dim[0], (size_t)dim[0] * dim[1]};
  int maxn = dim[0] > dim[1] ? dim[0] : dim[1];
  if (dim[2] > maxn) maxn = dim[2];
  double *f = malloc(sizeof(double) * maxn), *d = malloc(sizeof(double) * maxn);
  double *z = malloc(sizeof(double) * (maxn + 1));
  int *v = malloc(sizeof(int) * maxn);
  if (!f || !d || !z || !v) {
    free(f); free(d); free(z); free(v);
    return TP_ENOMEM;
  }
  for (size_t i = 0; i < N; i++) d2[i] = in[i] ? (float)FAR : 0.0f;
  for (int a = 0; a < 3; a++) {
    int len = dim[a];
    if (len < 2) continue;
    /* the lines along axis a: every voxel whose coordinate along a is 0 */
    int o1 = (a + 1) % 3, o2 = (a + 2) % 3;
    for (int j2 = 0; j2 < dim[o2]; j2++)
      for (int j1 = 0; j1 < dim[o1]; j1++) {
        size_t base = (size_t)j1 * stride[o1] + (size_t)j2 * stride[o2];
        for (int q = 0; q < len; q++) f[q] = d2[base + q * stride[a]];
        edt1(f, len, sp[a], d, v, z);
        for (int q = 0; q < len; q++) d2[base + q * stride[a]] = (float)(d[q] < FAR ? d[q] : FAR);
      }
  }
  free(f); free(d); free(z); free(v);
  return 0;
}

/* ---- floods, boxes ---- */

/* out = the 6-connected part of {ok != 0} holding s (0/1); returns its voxels (0 if !ok[s]) */
static long long flood(const uint8_t *ok, const int dim[3], size_t s, uint8_t *out, uint32_t *q)
{
  size_t N = vol_nvox3(dim);
  memset(out, 0, N);
  if (!ok[s]) return 0;
  size_t head = 0, tail = 0;
  q[tail++] = (uint32_t)s;
  out[s] = 1;
  while (head < tail) {
    size_t v = q[head++];
    size_t nb[6];
    int nn = vol_neighbours6(v, dim, nb);
    for (int k = 0; k < nn; k++)
      if (ok[nb[k]] && !out[nb[k]]) {
        out[nb[k]] = 1;
        q[tail++] = (uint32_t)nb[k];
      }
  }
  return (long long)tail;
}

/* fills the background parts of m not connected to the grid's border: 6-connected in 3-D
 * (planar 0: the cavities), or 4-connected within each k plane to that plane's border (planar 1:
 * the holes of every slice's cross-section, e.g. an organ's vessels crossing the slice) */
static int fill_holes(uint8_t *m, const int dim[3], int planar)
{
  size_t N = vol_nvox3(dim);
  int n0 = dim[0], n1 = dim[1], n2 = dim[2];
  uint8_t *outside = calloc(N, 1);
  uint32_t *q = malloc(sizeof(uint32_t) * N);
  if (!outside || !q) { free(outside); free(q); return TP_ENOMEM; }
  size_t head = 0, tail = 0;
  for (int z = 0; z < n2; z++)
    for (int y = 0; y < n1; y++)
      for (int x = 0; x < n0; x++)
        if (x == 0 || y == 0 || x == n0 - 1 || y == n1 - 1 || (!planar && (z == 0 || z == n2 - 1))) {
          size_t v = ((size_t)z * n1 + y) * n0 + x;
          if (!m[v] && !outside[v]) { outside[v] = 1; q[tail++] = (uint32_t)v; }
        }
  while (head < tail) {
    size_t v = q[head++];
    size_t nb[6];
    int nn = vol_neighbours6(v, dim, nb);
    for (int k = 0; k < nn; k++) {
      if (planar && nb[k] / ((size_t)n0 * n1) != v / ((size_t)n0 * n1)) continue;
      if (!m[nb[k]] && !outside[nb[k]]) { outside[nb[k]] = 1; q[tail++] = (uint32_t)nb[k]; }
    }
  }
  for (size_t v = 0; v < N; v++)
    if (!outside[v]) m[v] = 1;
  free(outside);
  free(q);
  return 0;
}

/* copies box [lo, hi) of a full grid of elements of size es into a packed buffer (dir 0) or
 * back (dir 1) */
static void box_copy(void *full, const int dim[3], void *part, const int lo[3], const int hi[3],
                     size_t es, int dir)
{
  int d0 = hi[0] - lo[0], d1 = hi[1] - lo[1];
  for (int z = lo[2]; z < hi[2]; z++)
    for (int y = lo[1]; y < hi[1]; y++) {
      char *f = (char *)full + (((size_t)z * dim[1] + y) * dim[0] + lo[0]) * es;
      char *p = (char *)part + (((size_t)(z - lo[2]) * d1 + (y - lo[1])) * d0) * es;
      if (dir == 0) memcpy(p, f, (size_t)d0 * es);
      else memcpy(f, p, (size_t)d0 * es);
    }
}

/* ---- stage 2: openings ---- */

/* the opening of m at radius r keeping s's part, given d2m = organ_edt2(m); work: N floats,
 * N bytes, N uint32 */
static long long open_at(const uint8_t *m, const float *d2m, const int dim[3], const double sp[3],
                         double r, size_t s, uint8_t *out, float *w2, uint8_t *wb, uint32_t *q)
{
  size_t N = vol_nvox3(dim);
  float r2 = (float)(r * r);
  for (size_t v = 0; v < N; v++) wb[v] = m[v] && d2m[v] > r2;
  if (!flood(wb, dim, s, out, q)) return 0;
  /* distance to the core: the transform of the core's complement */
  for (size_t v = 0; v < N; v++) wb[v] = !out[v];
  if (organ_edt2(wb, dim, sp, w2)) return TP_ENOMEM;
  float lim = (float)(r * r * (1 + 1e-6));
  for (size_t v = 0; v < N; v++) wb[v] = m[v] && w2[v] <= lim;
  return flood(wb, dim, s, out, q);
}

long long organ_open(const uint8_t *m, const int dim[3], const double sp[3], double r, size_t s,
                     uint8_t *out)
{
  size_t N = vol_nvox3(dim);
  float *d2 = malloc(sizeof(float) * N), *w2 = malloc(sizeof(float) * N);
  uint8_t *wb = malloc(N);
  uint32_t *q = malloc(sizeof(uint32_t) * N);
  long long n = TP_ENOMEM;
  if (d2 && w2 && wb && q && N <= UINT32_MAX && !organ_edt2(m, dim, sp, d2))
    n = open_at(m, d2, dim, sp, r, s, out, w2, wb, q);
  free(d2); free(w2); free(wb); free(q);
  return n;
}

/* from voxel s up the distance map d2, to the deepest of the 26 neighbours while it is deeper:
 * a seed near the organ's surface is moved to the organ's thick part */
static size_t climb(const float *d2, const int dim[3], size_t s)
{
  int n0 = dim[0], n1 = dim[1], n2 = dim[2];
  for (;;) {
    int x = (int)(s % n0), y = (int)(s / n0 % n1), z = (int)(s / ((size_t)n0 * n1));
    size_t best = s;
    for (int dz = -1; dz <= 1; dz++)
      for (int dy = -1; dy <= 1; dy++)
        for (int dx = -1; dx <= 1; dx++) {
          int a = x + dx, b = y + dy, c = z + dz;
          if (a < 0 || b < 0 || c < 0 || a >= n0 || b >= n1 || c >= n2) continue;
          size_t u = ((size_t)c * n1 + b) * n0 + a;
          if (d2[u] > d2[best]) best = u;
        }
    if (best == s || d2[best] >= FAR) return best;
    s = best;
  }
}

/* the scan of stage 2 on region m (box grid dim, seed s): m is replaced by the opening chosen,
 * *anchor gets the voxel the openings were anchored at */
static int open_scan(uint8_t *m, const int dim[3], const double sp[3], size_t s,
                     const struct organ_params *p, struct organ_stats *st, size_t *anchor)
{
  size_t N = vol_nvox3(dim);
  float *d2 = malloc(sizeof(float) * N), *w2 = malloc(sizeof(float) * N);
  uint8_t *wb = malloc(N), *cur = malloc(N), *best = malloc(N);
  uint32_t *q = malloc(sizeof(uint32_t) * N);
  int rc = TP_ENOMEM;
  if (!d2 || !w2 || !wb || !cur || !best || !q || N > UINT32_MAX) goto fail;
  if ((rc = organ_edt2(m, dim, sp, d2))) goto fail;
  st->seed_depth_mm = d2[s] >= FAR ? HUGE_VAL : sqrt(d2[s]);
  s = climb(d2, dim, s);
  *anchor = s;
  st->anchor_depth_mm = d2[s] >= FAR ? HUGE_VAL : sqrt(d2[s]);
  double rmax = fmin(p->open_max_mm, p->open_depth_frac * st->anchor_depth_mm);
  double r = p->open_min_mm;
  long long v0 = open_at(m, d2, dim, sp, r, s, best, w2, wb, q);
  if (v0 < 0) { rc = (int)v0; goto fail; }
  if (v0 == 0) { /* the seed is not deeper than r_min: leave the region as it is */
    st->open_mm = 0;
    rc = 0;
    goto fail;
  }
  st->open_mm = r;
  st->leak_drop = 0;
  st->nscan = 1;
  st->scan_r[0] = r;
  st->scan_v[0] = v0;
  long long prev = v0;
  for (int k = 1; k < ORGAN_SCAN_MAX; k++) {
    r = p->open_min_mm + k * p->open_step_mm;
    if (r > rmax + 1e-9) break;
    long long v = open_at(m, d2, dim, sp, r, s, cur, w2, wb, q);
    if (v < 0) { rc = (int)v; goto fail; }
    if (v == 0) break;
    st->scan_r[st->nscan] = r;
    st->scan_v[st->nscan++] = v;
    double drop = 1.0 - (double)v / (double)prev;
    if (drop >= p->leak_drop) {
      memcpy(best, cur, N);
      st->open_mm = r;
      st->leak_drop = drop;
    }
    prev = v;
  }
  memcpy(m, best, N);
  rc = 0;
fail:
  free(d2); free(w2); free(wb); free(cur); free(best); free(q);
  return rc;
}

/* stage 2 on region reg (grown from seed): the leak-cut scan on the region's box (one voxel of
 * outside around it); reg gets the opened region, st the stage's figures (and grown_voxels), grown
 * (may be NULL) a copy of the region before the cut. On failure reg is freed */
static int open_region(struct mask *reg, const int seed[3], const struct organ_params *p, const double sp[3],
                       uint8_t *grown, struct organ_stats *st)
{
  int rc;
  uint8_t *bm = NULL;
  size_t N = vol_nvox3(reg->dim);
  st->grown_voxels = 0;
  for (size_t v = 0; v < N; v++) st->grown_voxels += reg->data[v];
  if (grown) memcpy(grown, reg->data, N);
  int lo[3], hi[3], one[3] = {1, 1, 1};
  if ((rc = mask_bbox(reg->data, reg->dim, one, lo, hi))) goto fail;
  int bd[3] = {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]};
  size_t bn = vol_nvox3(bd);
  size_t bs = ((size_t)(seed[2] - lo[2]) * bd[1] + (seed[1] - lo[1])) * bd[0] + (seed[0] - lo[0]);
  if (!(bm = malloc(bn))) { rc = TP_ENOMEM; goto fail; }
  box_copy(reg->data, reg->dim, bm, lo, hi, 1, 0);
  size_t ba = bs;
  st->nscan = 0;
  st->open_mm = 0;
  st->leak_drop = 0;
  if ((rc = open_scan(bm, bd, sp, bs, p, st, &ba))) goto fail;
  st->anchor[0] = (int)(ba % bd[0]) + lo[0];
  st->anchor[1] = (int)(ba / bd[0] % bd[1]) + lo[1];
  st->anchor[2] = (int)(ba / ((size_t)bd[0] * bd[1])) + lo[2];
  memset(reg->data, 0, N);
  box_copy(reg->data, reg->dim, bm, lo, hi, 1, 1);
  rc = 0;
fail:
  free(bm);
  if (rc) mask_free(reg);
  return rc;
}

/* stages 1-2: region growing with rgp from seed inside domain (NULL = all), then open_region;
 * *reg (allocated here) gets the opened region, mean/sd/growth the grown region's statistics
 * (rgrow_segment's) */
static int grow_open(const struct volume *img, const struct mask *domain, const int seed[3],
                     const struct rgrow_params *rgp, const struct organ_params *p, const double sp[3],
                     struct mask *reg, uint8_t *grown, struct organ_stats *st, double *mean, double *sd,
                     double *growth, char *err, size_t errlen)
{
  int rc = rgrow_segment(img, domain, seed, rgp, reg, mean, sd, growth, err, errlen);
  return rc ? rc : open_region(reg, seed, p, sp, grown, st);
}

/* a region of stages 1-2 that grew through no neck: the scan cut no leak, and the smallest
 * opening itself lost less than a leak's share of the grown region (on a coarse grid the scan
 * may hold that one radius only) */
static int no_leak(const struct mask *reg, const struct organ_stats *st, const struct organ_params *p)
{
  long long n = 0;
  size_t N = vol_nvox3(reg->dim);
  for (size_t v = 0; v < N; v++) n += reg->data[v] != 0;
  return st->open_mm > 0 && st->leak_drop == 0 && (double)n >= (1.0 - p->leak_drop) * (double)st->grown_voxels;
}

/* adds to region a the voxels excluded from dom (dom 0) that lie inside the closing of a by a ball
 * of radius r mm (the dilation by r, then the erosion by r: in the gaps and bays of a narrower
 * than 2r); on a's box with a margin of r, so that the dilation has an outside within the box.
 * Returns the voxels added or TP_ENOMEM */
static long long close_fill(uint8_t *a, const uint8_t *dom, const int dim[3], const double sp[3], double r)
{
  int margin[3], lo[3], hi[3];
  for (int k = 0; k < 3; k++) margin[k] = (int)ceil(r / sp[k]) + 1;
  if (mask_bbox(a, dim, margin, lo, hi)) return 0; /* a is empty */
  int bd[3] = {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]};
  size_t bn = vol_nvox3(bd);
  uint8_t *ba = calloc(bn, 1), *bdom = calloc(bn, 1), *wb = calloc(bn, 1);
  float *d2 = malloc(sizeof(float) * bn);
  long long n = TP_ENOMEM;
  if (!ba || !bdom || !wb || !d2) goto fail;
  box_copy(a, dim, ba, lo, hi, 1, 0);
  box_copy((void *)dom, dim, bdom, lo, hi, 1, 0);
  float r2 = (float)(r * r), lim = (float)(r * r * (1 + 1e-6));
  for (size_t v = 0; v < bn; v++) wb[v] = !ba[v];
  if (organ_edt2(wb, bd, sp, d2)) goto fail;
  for (size_t v = 0; v < bn; v++) wb[v] = d2[v] <= lim; /* a dilated by r */
  if (organ_edt2(wb, bd, sp, d2)) goto fail;
  n = 0;
  for (size_t v = 0; v < bn; v++)
    if (!bdom[v] && !ba[v] && d2[v] > r2) { /* ... eroded by r */
      ba[v] = 1;
      n++;
    }
  box_copy(a, dim, ba, lo, hi, 1, 1);
fail:
  free(ba); free(bdom); free(wb); free(d2);
  return n;
}

/* after a leak: the thick parts of what the cut took off that the trend's region meets broadly,
 * added to dom (organ.h, stage 1). grown: the first growth, kept: its opening at the cut's radius
 * r, t: the trend's region grown inside dom (outside all of grown minus kept). The thick parts
 * are the opening's other cores at r (the voxels of grown deeper than r outside kept), dilated
 * by r back inside grown; each connected one whose faces against t add up to more than the
 * cross-section of the ball that cut it (pi r^2: a contact wider than the neck the cut found)
 * goes back into dom. On grown's box with one voxel of margin. Returns the voxels added or
 * TP_ENOMEM */
static long long readmit_broad(const uint8_t *grown, const uint8_t *kept, const uint8_t *t, uint8_t *dom,
                               const int dim[3], const double sp[3], double r)
{
  int lo[3], hi[3], one[3] = {1, 1, 1};
  if (mask_bbox(grown, dim, one, lo, hi)) return 0;
  int bd[3] = {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]};
  size_t bn = vol_nvox3(bd);
  uint8_t *g = malloc(bn), *k = malloc(bn), *bt = malloc(bn), *part = malloc(bn), *wb = calloc(bn, 1);
  float *d2 = malloc(sizeof(float) * bn);
  uint32_t *q = malloc(sizeof(uint32_t) * bn);
  long long n = TP_ENOMEM;
  if (!g || !k || !bt || !part || !wb || !d2 || !q || bn > UINT32_MAX) goto fail;
  box_copy((void *)grown, dim, g, lo, hi, 1, 0);
  box_copy((void *)kept, dim, k, lo, hi, 1, 0);
  box_copy((void *)t, dim, bt, lo, hi, 1, 0);
  float r2 = (float)(r * r), lim = (float)(r * r * (1 + 1e-6));
  if (organ_edt2(g, bd, sp, d2)) goto fail;
  for (size_t v = 0; v < bn; v++) wb[v] = !(g[v] && !k[v] && d2[v] > r2); /* not a core outside kept */
  if (organ_edt2(wb, bd, sp, d2)) goto fail;
  for (size_t v = 0; v < bn; v++) part[v] = g[v] && !k[v] && d2[v] <= lim;
  /* face areas along each axis: the product of the other two spacings */
  double face[3] = {sp[1] * sp[2], sp[0] * sp[2], sp[0] * sp[1]}, need = M_PI * r * r;
  size_t stride[3] = {1, (size_t)bd[0], (size_t)bd[0] * bd[1]};
  n = 0;
  for (size_t s0 = 0; s0 < bn; s0++) {
    if (part[s0] != 1) continue;
    /* the connected thick part holding s0 (marked 2 while measured) and its faces against t */
    size_t head = 0, tail = 0;
    q[tail++] = (uint32_t)s0;
    part[s0] = 2;
    double area = 0;
    while (head < tail) {
      size_t v = q[head++], nb[6];
      int nn = vol_neighbours6(v, bd, nb);
      for (int j = 0; j < nn; j++) {
        size_t u = nb[j], dv = u > v ? u - v : v - u;
        if (bt[u]) area += face[dv == stride[0] ? 0 : dv == stride[1] ? 1 : 2];
        if (part[u] == 1) {
          part[u] = 2;
          q[tail++] = (uint32_t)u;
        }
      }
    }
    uint8_t mark = area > need ? 3 : 4;
    for (size_t i = 0; i < tail; i++) part[q[i]] = mark;
    if (mark == 3) n += (long long)tail;
  }
  /* back to the full grid: dom gets the broad parts */
  for (int z = lo[2]; z < hi[2]; z++)
    for (int y = lo[1]; y < hi[1]; y++)
      for (int x = lo[0]; x < hi[0]; x++)
        if (part[((size_t)(z - lo[2]) * bd[1] + (y - lo[1])) * bd[0] + (x - lo[0])] == 3)
          dom[((size_t)z * dim[1] + y) * dim[0] + x] = 1;
fail:
  free(g); free(k); free(bt); free(part); free(wb); free(d2); free(q);
  return n;
}

/* ---- stage 4: the LBF's removals kept where the intensity supports them ---- */

long long organ_pv_restore(const float *I, const uint8_t *region, const uint8_t *outside,
                           const uint8_t *dom, uint8_t *res, const int dim[3], const double sp[3],
                           double r_mm, double margin)
{
  size_t n = vol_nvox3(dim);
  int r[3];
  for (int a = 0; a < 3; a++) {
    r[a] = (int)lround(r_mm / (sp[a] > 0 ? sp[a] : 1));
    if (r[a] < 1) r[a] = 1;
  }
  float *si = malloc(sizeof(float) * n), *ci = malloc(sizeof(float) * n);
  float *so = malloc(sizeof(float) * n), *co = malloc(sizeof(float) * n);
  uint8_t *add = malloc(n);
  long long total = TP_ENOMEM;
  if (!si || !ci || !so || !co || !add) goto fail;
  /* the outside's local fit (fixed) */
  for (size_t v = 0; v < n; v++) {
    so[v] = outside[v] ? I[v] : 0.0f;
    co[v] = outside[v] ? 1.0f : 0.0f;
  }
  if (rgrow_box_mean(so, dim, r, so) || rgrow_box_mean(co, dim, r, co)) goto fail;
  total = 0;
  for (int pass = 0; pass < ORGAN_PV_PASSES; pass++) {
    /* the organ's local fit: the refined region with the voxels given back so far */
    for (size_t v = 0; v < n; v++) {
      si[v] = res[v] ? I[v] : 0.0f;
      ci[v] = res[v] ? 1.0f : 0.0f;
    }
    if (rgrow_box_mean(si, dim, r, si) || rgrow_box_mean(ci, dim, r, ci)) { total = TP_ENOMEM; goto fail; }
    long long k = 0;
    for (size_t v = 0; v < n; v++) {
      add[v] = 0;
      if (!region[v] || res[v] || (dom && !dom[v]) || ci[v] <= 0 || co[v] <= 0) continue;
      /* eq. 23's fitting term on the voxel alone (lambda1 = lambda2): nearer the outside's fit
       * than the organ's by more than the margin, or it goes back */
      double fi = si[v] / ci[v], fo = so[v] / co[v];
      if ((I[v] - 0.5 * (fi + fo)) * (fi >= fo ? 1 : -1) >= -margin) {
        add[v] = 1;
        k++;
      }
    }
    if (!k) break;
    for (size_t v = 0; v < n; v++) res[v] |= add[v];
    total += k;
  }
fail:
  free(si); free(ci); free(so); free(co); free(add);
  return total;
}

/* ---- stage 5: the partial-volume layer outside the region added where the intensity supports it ---- */

long long organ_pv_add(const float *I, const uint8_t *region, const uint8_t *outside, const uint8_t *dom,
                       uint8_t *res, const int dim[3], const double sp[3], double r_mm, double margin,
                       double k_sd, double min_tol, const int axes[3])
{
  size_t n = vol_nvox3(dim);
  int r[3];
  for (int a = 0; a < 3; a++) {
    r[a] = (int)lround(r_mm / (sp[a] > 0 ? sp[a] : 1));
    if (r[a] < 1) r[a] = 1;
  }
  /* the organ's own intensity band: region growing's acceptance (mean +- max(k s.d., tol)) over
   * the refined region, on the voxel itself */
  double s1 = 0, s2 = 0;
  size_t m = 0;
  for (size_t v = 0; v < n; v++)
    if (res[v]) {
      s1 += I[v];
      s2 += (double)I[v] * I[v];
      m++;
    }
  if (!m) return 0;
  double mu = s1 / m, sd = sqrt(fmax(0, s2 / m - mu * mu)), tol = fmax(k_sd * sd, min_tol);
  float *si = malloc(sizeof(float) * n), *ci = malloc(sizeof(float) * n);
  float *so = malloc(sizeof(float) * n), *co = malloc(sizeof(float) * n);
  uint8_t *add = calloc(n, 1);
  long long k = TP_ENOMEM;
  if (!si || !ci || !so || !co || !add) goto fail;
  for (size_t v = 0; v < n; v++) {
    si[v] = res[v] ? I[v] : 0.0f;
    ci[v] = res[v] ? 1.0f : 0.0f;
    so[v] = outside[v] ? I[v] : 0.0f;
    co[v] = outside[v] ? 1.0f : 0.0f;
  }
  if (rgrow_box_mean(si, dim, r, si) || rgrow_box_mean(ci, dim, r, ci) || rgrow_box_mean(so, dim, r, so) ||
      rgrow_box_mean(co, dim, r, co))
    goto fail;
  k = 0;
  size_t sy = (size_t)dim[0], sz = (size_t)dim[0] * dim[1];
  for (int z = 1; z < dim[2] - 1; z++)
    for (int y = 1; y < dim[1] - 1; y++)
      for (int x = 1; x < dim[0] - 1; x++) {
        size_t v = z * sz + y * sy + x;
        if (region[v] || res[v] || (dom && !dom[v]) || ci[v] <= 0 || co[v] <= 0) continue;
        if (!(axes[0] && (res[v - 1] || res[v + 1])) && !(axes[1] && (res[v - sy] || res[v + sy])) &&
            !(axes[2] && (res[v - sz] || res[v + sz])))
          continue;
        if (fabs(I[v] - mu) > tol) continue;
        /* eq. 23's fitting term on the voxel alone, as stage 4 with the sides swapped: nearer the
         * organ's fit than the outside's by more than the margin, where the fits differ by more
         * than the margin each side of their midpoint (against a neighbour of the organ's
         * density, at a neck stage 2 cut, a noisy voxel would pass half the time) */
        double fi = si[v] / ci[v], fo = so[v] / co[v];
        if (fabs(fi - fo) >= 2 * margin && (I[v] - 0.5 * (fi + fo)) * (fi >= fo ? 1 : -1) >= margin) {
          add[v] = 1;
          k++;
        }
      }
  for (size_t v = 0; v < n; v++) res[v] |= add[v];
fail:
  free(si); free(ci); free(so); free(co); free(add);
  return k;
}

/* after a leak: the trend's region res (grown inside dom) with the cut-off voxels in its gaps
 * given back (close_fill at the first cut's radius r), then opened by its own scan (st2). What
 * the cut took off holds, besides the neighbour, the organ's own tissue that the one mean took
 * only in part (another perfusion territory at the band's edge: a lattice of voxels, thin
 * everywhere, that the smallest opening erases). Excluded, it riddles the trend's region with
 * holes, and the opening of that region loses a leak's share. So the cut-off voxels in the gaps
 * of the trend's region (inside its closing at the cut's radius: gaps narrower than the necks the
 * cut found) are given back to it before its own cut; the neighbour beyond the necks is not in
 * such a gap */
static int trend_cut(struct mask *res, const struct mask *dom, const int seed[3], const struct organ_params *p,
                     const double sp[3], double r, struct organ_stats *st2)
{
  if (r > 0) {
    long long k = close_fill(res->data, dom->data, res->dim, sp, r);
    if (k < 0) {
      mask_free(res);
      return (int)k;
    }
    st2->given_back = k;
  }
  return open_region(res, seed, p, sp, NULL, st2);
}

/* the trend's growth had stopped: its last pass added no more than a leak's share of the
 * region (rgrow_segment's growth). The band about the trend comes from the residuals of the
 * region the last pass grew; a trend that walks out of the organ takes in rim voxels whose
 * residuals widen the band pass by pass, and at the pass cap it is still growing fast (a spleen
 * seed at 3.5 mm after its leak cut: the band 14 -> 25 HU over nine passes while the region stays
 * the spleen's 4.7-5.7 k voxels, then 6.0 k -> 14.0 k -> 19.5 k voxels at the cap, 14 k of them
 * outside the spleen at about 22 HU); an organ's trend has stopped or changes by a few voxels */
static int trend_stopped(double growth, const struct organ_params *p)
{
  return growth <= p->leak_drop;
}

/* the trend's region is kept when its growth had stopped, its mean mu2 is within the first
 * region's band (mu1 +- max(k sd1, tol)) and not below min_mean, and, after a leak (grown1 > 0),
 * its own growth tv is no larger than the first growth */
static int trend_kept(double mu1, double sd1, double mu2, double growth, long long tv, long long grown1,
                      const struct organ_params *p)
{
  return trend_stopped(growth, p) && mu2 >= p->min_mean && fabs(mu2 - mu1) <= fmax(p->rg.k * sd1, p->rg.min_tol) &&
         (!grown1 || tv <= grown1);
}

/* after a leak whose trend was refused (it found a way out beyond the first growth, or was still
 * growing): the region kept is the first one's cut, which holds every neighbour the one mean's band
 * reached across a broad contact, where no neck is there to cut (a liver seed whose first band,
 * 79 +- 72 HU, took the diaphragm's and the abdominal wall's muscle along the liver's dome: 17 k
 * of the cut region's 200 k voxels, at about 55 HU). The trend grown inside that cut region
 * cannot walk out of it, and it stops where the organ's density meets the neighbour's within it,
 * as it does outside (the trend refused had taken the whole liver before running on into the
 * fat). It starts from the anchor's ball, not the seed's: the seed ball's statistics are the
 * ones whose band reached the neighbours, and a seed in a spot of the organ darker than its
 * surroundings starts at the neighbour's density (a liver seed whose ball is 57 +- 4 HU, in
 * local means of 62-65 HU, beside muscle of 35-50 HU: its trend from the seed keeps the muscle
 * and the whole cut region); the anchor is the cut region's thick part, where the scan anchored
 * the cut and whose part the result keeps, and its ball lies in the organ's interior. That
 * region is kept when it holds the seed (the voxel clicked) and passes trend_kept's tests (it
 * is no larger than the first growth by construction), else the trend grown from the seed is
 * judged so. It is not cut again: it lies inside a region the scan has opened, and on a coarse
 * grid the smallest opening takes a layer of the organ's rim each time. st keeps the first
 * growth's figures and its cut's, the anchor when the region holds it (else the seed), and gets
 * trend_inside = 1. Returns 0, TP_ENOMEM or rgrow_segment's error (*reg is kept either way;
 * freed by the caller) */
static int trend_inside(const struct volume *img, struct mask *reg, const int seed[3], const struct organ_params *p,
                        double mu1, double sd1, struct organ_stats *st, char *err, size_t errlen)
{
  struct mask t = {0};
  double mu, g;
  size_t a = ((size_t)st->anchor[2] * img->dim[1] + st->anchor[1]) * img->dim[0] + st->anchor[0];
  size_t sv = ((size_t)seed[2] * img->dim[1] + seed[1]) * img->dim[0] + seed[0];
  /* k = 0: from the anchor (when the cut region holds it and it is not the seed), k = 1: from the seed */
  for (int k = reg->data[a] && a != sv ? 0 : 1; k < 2; k++) {
    int rc = rgrow_segment(img, reg, k ? seed : st->anchor, &p->rg, &t, &mu, NULL, &g, err, errlen);
    if (rc) return rc;
    if (t.data[sv] && trend_kept(mu1, sd1, mu, g, 0, 0, p)) break;
    mask_free(&t);
  }
  if (!t.data) return 0;
  if (!t.data[a]) memcpy(st->anchor, seed, sizeof st->anchor);
  mask_free(reg);
  *reg = t;
  st->trend_inside = 1;
  return 0;
}

/* ---- the pipeline ---- */

/* Stages 1-2 from seed with a first statistics ball of radius_mm (the one mean, the leak cut,
 * then the adaptive trend as organ_segment says): *reg (empty on entry) the region kept, st its
 * figures (adapted when the trend's region is kept), *mu1 / *sd1 the first band's statistics,
 * *mu2 the trend's mean, *refused 1 when the first growth leaked and the trend after it was not
 * kept. grown: N bytes of scratch (grow_open's). Returns 0, TP_ENOMEM or rgrow_segment's error
 * (*reg freed by the caller either way) */
static int grow_trend(const struct volume *img, const int seed[3], double radius_mm,
                      const struct organ_params *p, const double sp[3], uint8_t *grown, struct mask *reg,
                      struct organ_stats *st, double *mu1p, double *sd1p, double *mu2p, int *refused,
                      char *err, size_t errlen)
{
  struct mask dom = {0}, dom2 = {0}, res = {0}, res2 = {0};
  struct rgrow_params rg1 = p->rg;
  rg1.adapt_radius_mm = 0;
  rg1.seed_radius_mm = radius_mm;
  size_t N = vol_nvox3(img->dim);
  double mu1 = 0, sd1 = 0, mu2 = 0, g2 = 0;
  int rc;
  *refused = 0;
  if ((rc = grow_open(img, NULL, seed, &rg1, p, sp, reg, grown, st, &mu1, &sd1, NULL, err, errlen))) goto fail;
  /* a region that leaked is grown adaptively outside what the cut took off (the neighbour the
   * one mean reached through a neck): the trend may then follow the organ's own drift but not
   * that neck again (let through it, it runs down the leak: 86 % of the body from a spleen
   * seed). Only from a seed voxel the cut kept (else it is not in the domain) */
  int leaked = !no_leak(reg, st, p);
  size_t sv = ((size_t)seed[2] * img->dim[1] + seed[1]) * img->dim[0] + seed[0];
  if (p->rg.adapt_radius_mm > 0 && (!leaked || reg->data[sv])) {
    struct organ_stats st2 = *st;
    long long trend_voxels = 0; /* after a leak: the trend's own growth, before the gaps' fill */
    int readmitted = 0;
    if (leaked) {
      if ((rc = mask_alloc(&dom, img->dim))) goto fail;
      for (size_t v = 0; v < N; v++) dom.data[v] = !grown[v] || reg->data[v];
      if ((rc = rgrow_segment(img, &dom, seed, &p->rg, &res, &mu2, NULL, &g2, err, errlen))) goto fail;
      for (size_t v = 0; v < N; v++) trend_voxels += res.data[v];
      /* what the cut took off may hold thick parts of the organ itself: a perfusion territory at
       * the one mean's band edge, taken riddled with holes, erodes like a thin part and falls
       * off at a radius above the leak's neck, so the scan's largest cut takes it with the
       * leak. The trend's region meets such a part along a broad face (the organ's own cross
       * section), a neighbour beyond a neck only across the neck: grown again with the broad
       * parts readmitted, that region is kept when it passes the tests below; else the one
       * grown outside all of the cut-off part */
      if (st->open_mm > 0) {
        if ((rc = mask_alloc(&dom2, img->dim))) goto fail;
        memcpy(dom2.data, dom.data, N);
        long long k = readmit_broad(grown, reg->data, res.data, dom2.data, img->dim, sp, st->open_mm);
        if (k < 0) { rc = (int)k; goto fail; }
        if (k > 0) {
          struct organ_stats st3 = *st;
          double mu3, g3;
          long long tv3 = 0;
          /* kept when it grew by no more than the parts readmitted: the organ's own part is filled
           * and stops the trend at the organ's edge, a way out of the organ grows beyond it (a
           * spleen seed at 2 mm: 102 k voxels readmitted, 644 k more grown, into the fat); its
           * own cut only then. (Not a cap on the growth: a pass of the trend may overshoot what
           * its last pass keeps) */
          if ((rc = rgrow_segment(img, &dom2, seed, &p->rg, &res2, &mu3, NULL, &g3, err, errlen))) goto fail;
          for (size_t v = 0; v < N; v++) tv3 += res2.data[v];
          int ok3 = tv3 - trend_voxels <= k && trend_stopped(g3, p);
          if (ok3 && (rc = trend_cut(&res2, &dom2, seed, p, sp, st->open_mm, &st3))) goto fail;
          if (ok3 && trend_kept(mu1, sd1, mu3, g3, tv3, st->grown_voxels, p)) {
            mask_free(&res);
            res = res2;
            memset(&res2, 0, sizeof res2);
            st3.readmitted = k;
            st2 = st3;
            mu2 = mu3;
            g2 = g3;
            trend_voxels = tv3;
            readmitted = 1;
          }
          mask_free(&res2);
        }
        mask_free(&dom2);
      }
      if (!readmitted) rc = trend_cut(&res, &dom, seed, p, sp, st->open_mm, &st2);
    } else {
      rc = grow_open(img, NULL, seed, &p->rg, p, sp, &res, NULL, &st2, &mu2, NULL, &g2, err, errlen);
    }
    mask_free(&dom);
    if (rc) goto fail;
    /* after a leak, also the trend's growth no larger than the first growth (the organ and what
     * leaked from it): a trend that grew beyond that outside the cut-off part found a way out of
     * its own (on a 3.5 mm grid, where the scan holds two radii, 60 % of the body from a spleen
     * seed). After a leak the region kept is the one its own scan opened, as the first region is,
     * so it need not be leak-free itself: on a coarse grid the smallest opening (two voxel
     * layers, 10 mm on a 5 mm grid) takes more than a leak's share of any organ's thin parts and
     * rim */
    if (leaked ? trend_kept(mu1, sd1, mu2, g2, trend_voxels, st->grown_voxels, p)
               : no_leak(&res, &st2, p) && trend_kept(mu1, sd1, mu2, g2, 0, 0, p)) {
      mask_free(reg);
      *reg = res;
      memset(&res, 0, sizeof res);
      *st = st2;
      st->adapted = 1;
    } else if (leaked) {
      *refused = 1;
    }
    mask_free(&res);
  }
  *mu1p = mu1;
  *sd1p = sd1;
  *mu2p = mu2;
  return 0;
fail:
  mask_free(&dom);
  mask_free(&dom2);
  mask_free(&res);
  mask_free(&res2);
  return rc;
}

int organ_segment(const struct volume *img, const int seed[3], const struct organ_params *p,
                  struct mask *out, struct organ_stats *st, char *err, size_t errlen)
{
  struct organ_stats local;
  if (!st) st = &local;
  memset(st, 0, sizeof *st);
  memset(out, 0, sizeof *out);
  struct mask reg = {0}, dom = {0}, dom2 = {0}, init = {0}, res = {0}, res2 = {0}, keep = {0};
  struct volume crop = {0};
  uint8_t *bm = NULL, *grown = NULL;
  float *dist = NULL;
  uint32_t *q = NULL;
  int rc;
  if (!img->data || img->dim[3] > 1 || p->open_min_mm <= 0 || p->open_step_mm <= 0 ||
      p->leak_drop <= 0 || p->band_mm < 0 || !(p->win_lo < p->win_hi)) {
    return tp_fail(err, errlen, TP_EINVAL, "organ: a 3-D volume and positive opening radii are required");
  }
  double sp[3];
  vol_spacing(img->ijk_to_lps, sp);
  size_t N = vol_nvox3(img->dim);
  int lo[3], hi[3];
  double t0 = clock_now();
  /* stages 1-2 with the region's one mean first; a region that grew through no neck (the scan
   * cut no leak) has stopped at the organ's edge or at a slow drift of its density inside it,
   * and is grown again with the adaptive trend (rgrow.h); one that leaked is grown again so too,
   * outside what the cut took off (below). That region is kept when it too grew
   * through no neck (a band that followed a drift out of the organ reaches the neighbours
   * through the necks the scan cuts), its mean stays inside the first region's acceptance band
   * (another territory of the organ shifts the mean by a fraction of the band) and above
   * min_mean (a drift into the surrounding fat, which has no neck to cut) */
  if (!(grown = malloc(N))) { rc = TP_ENOMEM; goto fail; }
  /* after a leak whose trend was refused, stages 1-2 once more with the first statistics from a
   * ball of the trend's radius about the seed (wide 1), kept when its trend is kept, else the
   * trend inside the first attempt's cut region (trend_inside). The seed's 5 mm ball samples one
   * spot of the organ, which is the organ's density where the organ is uniform; in an organ that
   * enhances unevenly (a spleen in stripes: a seed ball of 88 +- 11 HU in a bright stripe, the
   * darker parts about 73 HU) that spot's band takes the organ as a lattice, which the smallest
   * opening erases as if it were a leak (105 k -> 52 k voxels on the 2 mm grid), and the trend
   * after it runs out of the organ. The wider ball is the organ's density at the scale the trend
   * follows it; not the first attempt itself: where the 5 mm ball's band holds (every other seed
   * of the bench), the 10 mm ball's crosses more of the organ's contacts and costs up to 0.01
   * Dice */
  double mu1, sd1, mu2;
  int refused;
  if ((rc = grow_trend(img, seed, p->rg.seed_radius_mm, p, sp, grown, &reg, st, &mu1, &sd1, &mu2, &refused,
                       err, errlen)))
    goto fail;
  if (refused && p->rg.seed_radius_mm < p->rg.adapt_radius_mm) {
    struct organ_stats sw = {0};
    double muw1, sdw1, muw2;
    int rw;
    if ((rc = grow_trend(img, seed, p->rg.adapt_radius_mm, p, sp, grown, &keep, &sw, &muw1, &sdw1, &muw2, &rw,
                         err, errlen)))
      goto fail;
    /* its trend is judged against the seed ball's band as well: the wide ball's band is wider
     * where the ball crosses the organ's contacts (on a 3.5 mm grid a first growth of 45 HU s.d.
     * whose trend ran into the fat, 10 times the spleen at a mean of 37 HU) */
    if (sw.adapted && fabs(muw2 - mu1) <= fmax(p->rg.k * sd1, p->rg.min_tol)) {
      mask_free(&reg);
      reg = keep;
      memset(&keep, 0, sizeof keep);
      *st = sw;
      refused = 0;
    }
    mask_free(&keep);
  }
  /* the trend refused (from the wide ball too): the first attempt's cut region, the trend inside it */
  if (refused && (rc = trend_inside(img, &reg, seed, p, mu1, sd1, st, err, errlen))) goto fail;
  mask_free(&keep);
  free(grown);
  grown = NULL;
  double t1 = clock_now();
  st->seconds_grow = t1 - t0;
  double hu = 0;
  for (size_t v = 0; v < N; v++)
    if (reg.data[v]) {
      st->opened_voxels++;
      hu += img->data[v];
    }
  if (st->opened_voxels && hu / (double)st->opened_voxels < p->min_mean) {
    rc = tp_fail(err, errlen, TP_ESEG, "implausible organ: the grown region's mean is %.0f HU, below %.0f HU (fat or "
                 "air, not an organ): is the seed inside the organ?", hu / (double)st->opened_voxels, p->min_mean);
    goto fail;
  }
  double t2 = clock_now();
  st->seconds_open = t2 - t1;
  /* the organ is the part holding the anchor (the seed when stage 2 did not move it) */
  size_t s = ((size_t)st->anchor[2] * img->dim[1] + st->anchor[1]) * img->dim[0] + st->anchor[0];

  if (p->refine) {
    /* the band: voxels within band_mm of the region's surface, either side */
    int margin[3];
    for (int a = 0; a < 3; a++) margin[a] = (int)ceil(p->band_mm / sp[a]) + 1;
    if ((rc = mask_bbox(reg.data, reg.dim, margin, lo, hi))) goto fail;
    int cd[4] = {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1};
    size_t cn = vol_nvox3(cd);
    if ((rc = mask_alloc(&init, cd)) || (rc = mask_alloc(&dom, cd)) || (rc = vol_alloc(&crop, cd)))
      goto fail;
    box_copy(reg.data, reg.dim, init.data, lo, hi, 1, 0);
    box_copy(img->data, img->dim, crop.data, lo, hi, sizeof(float), 0);
    vol_mat_copy(crop.ijk_to_lps, img->ijk_to_lps);
    for (int r = 0; r < 3; r++)
      crop.ijk_to_lps[r][3] += img->ijk_to_lps[r][0] * lo[0] + img->ijk_to_lps[r][1] * lo[1] +
                               img->ijk_to_lps[r][2] * lo[2];
    vol_mat_copy(init.ijk_to_lps, crop.ijk_to_lps);
    vol_mat_copy(dom.ijk_to_lps, crop.ijk_to_lps);
    for (size_t v = 0; v < cn; v++) {
      float x = crop.data[v];
      crop.data[v] = x < p->win_lo ? (float)p->win_lo : x > p->win_hi ? (float)p->win_hi : x;
    }
    if (!(dist = malloc(sizeof(float) * cn)) || !(bm = malloc(cn))) { rc = TP_ENOMEM; goto fail; }
    float b2 = (float)(p->band_mm * p->band_mm);
    /* the band follows the organ's outline (bm: the region with the holes of its slices filled),
     * not the region's own boundary: the holes are the organ's vessels (the liver's portal and
     * hepatic veins cross every slice), part of the organ for the reference and for the
     * surgeon, where the LBF would take the parenchyma's partial-volume rim around each vessel
     * off; they stay out of the domain (neither phase: not in the fits, kept as stage 2 left
     * them). Inside: distance to the outline's outside; outside: distance to the outline */
    memcpy(bm, init.data, cn);
    if ((rc = fill_holes(bm, cd, 1))) goto fail;
    if ((rc = organ_edt2(bm, cd, sp, dist))) goto fail;
    for (size_t v = 0; v < cn; v++) dom.data[v] = init.data[v] && dist[v] <= b2;
    for (size_t v = 0; v < cn; v++) bm[v] = !bm[v];
    if ((rc = organ_edt2(bm, cd, sp, dist))) goto fail;
    for (size_t v = 0; v < cn; v++)
      if (bm[v] && dist[v] <= b2) dom.data[v] = 1;
    for (size_t v = 0; v < cn; v++) st->band_voxels += dom.data[v];
    memcpy(st->crop_lo, lo, sizeof lo);
    memcpy(st->crop_hi, hi, sizeof hi);
    struct lbf_params lp = p->lbf;
    lp.lo = p->win_lo;
    lp.hi = p->win_hi;
    if (lp.fit_shrink < 0) lp.fit_shrink = 0;
    lp.img_scratch = 0; /* stage 4 reads the crop after the LBF */
    if ((rc = lbf_segment(&crop, &dom, &init, &lp, &res, &st->lbf, err, errlen))) goto fail;
    st->lbf_ran = 1;
    for (size_t v = 0; v < cn; v++)
      if (!dom.data[v] || (!p->grow_out && !init.data[v])) res.data[v] = init.data[v];
    for (size_t v = 0; v < cn; v++) st->lbf_removed += init.data[v] && !res.data[v];
    /* stages 4 and 5 (organ.h): the outside is what stage 2 left out (bm), the fits' box of
     * half-width sqrt(3) sigma (K_sigma's variance), the margin in the band's noise s.d. */
    for (size_t v = 0; v < cn; v++) bm[v] = !init.data[v];
    double pv_margin = p->pv_margin_sd * lbf_noise_sd(&crop, dom.data), fit_mm = sqrt(3.0) * lp.sigma_mm;
    if (p->pv_restore) {
      long long k = organ_pv_restore(crop.data, init.data, bm, dom.data, res.data, cd, sp, fit_mm, pv_margin);
      if (k < 0) { rc = (int)k; goto fail; }
      st->pv_restored = k;
    }
    int br[3];
    rgrow_box_radii(img, &p->rg, br);
    if (p->pv_add && (br[0] || br[1] || br[2])) {
      long long k = organ_pv_add(crop.data, init.data, bm, dom.data, res.data, cd, sp, fit_mm, pv_margin, p->rg.k,
                                 p->rg.min_tol, br);
      if (k < 0) { rc = (int)k; goto fail; }
      st->pv_added = k;
    }
    box_copy(reg.data, reg.dim, res.data, lo, hi, 1, 1);
    st->seconds_refine = clock_now() - t2;
  }
  /* the part holding the seed, cavities filled */
  if ((rc = mask_alloc(out, img->dim))) goto fail;
  vol_mat_copy(out->ijk_to_lps, img->ijk_to_lps);
  if (!(q = malloc(sizeof(uint32_t) * N))) { rc = TP_ENOMEM; goto fail; }
  if (!reg.data[s]) {
    /* the LBF took the anchor off (an anchor on the region's rim: a seed beside a hole of the
     * region, on a coarse grid where the region's depth there is one voxel): the part nearest
     * to it */
    double best = HUGE_VAL;
    size_t bv = s;
    for (size_t v = 0; v < N; v++) {
      if (!reg.data[v]) continue;
      double dx = ((double)(v % img->dim[0]) - st->anchor[0]) * sp[0];
      double dy = ((double)(v / img->dim[0] % img->dim[1]) - st->anchor[1]) * sp[1];
      double dz = ((double)(v / ((size_t)img->dim[0] * img->dim[1])) - st->anchor[2]) * sp[2];
      double d = dx * dx + dy * dy + dz * dz;
      if (d < best) { best = d; bv = v; }
    }
    s = bv;
  }
  if (!flood(reg.data, img->dim, s, out->data, q)) {
    rc = tp_fail(err, errlen, TP_EEMPTY, "organ: the refined region is empty");
    goto fail;
  }
  if ((rc = fill_holes(out->data, out->dim, 0))) goto fail;
  rc = 0;
fail:
  if (rc) mask_free(out);
  free(bm);
  free(grown);
  free(dist);
  free(q);
  mask_free(&reg);
  mask_free(&dom);
  mask_free(&dom2);
  mask_free(&init);
  mask_free(&res);
  mask_free(&res2);
  mask_free(&keep);
  vol_free(&crop);
  return rc;
}
