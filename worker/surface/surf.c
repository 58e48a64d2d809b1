/* surf: OFF input/output, surface checks, volume, area and Hausdorff distance (see surf.h).
 *
 * DESIGN. Topology comes from one sort of the 3*nt directed edges by their undirected key: an
 * edge group of size one is open, of size over two non-manifold, of size two with equal
 * directions inconsistent. With every edge manifold, each triangle corner has a successor around
 * its vertex (across the corner's outgoing edge), and the cycles of that permutation are the
 * fans at each vertex: more than one cycle at a vertex is a pinch. Self-intersection: a uniform
 * grid over triangle bounding boxes; each pair of triangles whose boxes overlap is tested once,
 * in the cell holding the low corner of the boxes' intersection, by surf_tri_tri_v, which reduces
 * every case to exact segment-triangle tests (two triangles in general position meet iff an edge
 * of one meets the other; with a shared vertex, iff the edge opposite it in one meets the other;
 * with a shared edge, iff they are coplanar and fold onto the same side). Coplanar cases use the
 * 3-D predicate with an apex point off the plane, so orient3d remains the only predicate. */
#include "surf.h"

#include <errno.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#include "geom.h"
#include "pred.h"
#include "tp_err.h"

static int fail(char *err, size_t n, int code, const char *path, const char *why)
{
  if (err && n) snprintf(err, n, "%s: %s", path, why);
  return code;
}

void surface_free(struct surface *s)
{
  if (!s) return;
  free(s->xyz);
  free(s->tri);
  s->xyz = NULL;
  s->tri = NULL;
  s->nv = s->nt = 0;
}

/* ---- OFF ---- */

struct tok {
  char *p, *end; /* borrowed: the remaining text */
  long line;
};

static int next_tok(struct tok *t, char **s, char **e)
{
  for (;;) {
    while (t->p < t->end && (*t->p == ' ' || *t->p == '\t' || *t->p == '\r' || *t->p == '\n')) {
      if (*t->p == '\n') t->line++;
      t->p++;
    }
    if (t->p < t->end && *t->p == '#') {
      while (t->p < t->end && *t->p != '\n') t->p++;
      continue;
    }
    break;
  }
  if (t->p >= t->end) return -1;
  *s = t->p;
  while (t->p < t->end && !(*t->p == ' ' || *t->p == '\t' || *t->p == '\r' || *t->p == '\n' ||
                            *t->p == '#'))
    t->p++;
  *e = t->p;
  return 0;
}

static int tok_long(struct tok *t, long lo, long hi, long *v)
{
  char *s, *e, *x;
  if (next_tok(t, &s, &e)) return -1;
  char c = *e;
  *e = 0;
  errno = 0;
  long r = strtol(s, &x, 10);
  int ok = !errno && x == e && r >= lo && r <= hi;
  *e = c;
  if (!ok) return -1;
  *v = r;
  return 0;
}

static int tok_double(struct tok *t, double *v)
{
  char *s, *e, *x;
  if (next_tok(t, &s, &e)) return -1;
  char c = *e;
  *e = 0;
  double r = strtod(s, &x);
  int ok = x == e && isfinite(r);
  *e = c;
  if (!ok) return -1;
  *v = r;
  return 0;
}

int surf_read_off(const char *path, struct surface *out, char *err, size_t errlen)
{
  char *text = NULL, msg[160];
  size_t n = 0, cap = 1 << 20;
  int rc = 0;
  memset(out, 0, sizeof *out);
  gzFile g = gzopen(path, "rb");
  if (!g) return fail(err, errlen, errno == ENOENT ? TP_ENOENT : TP_EIO, path, strerror(errno));
  text = malloc(cap + 1);
  if (!text) {
    gzclose(g);
    return fail(err, errlen, TP_ENOMEM, path, "out of memory");
  }
  for (;;) {
    if (n == cap) {
      if (cap > ((size_t)1 << 33)) {
        rc = fail(err, errlen, TP_EOFF, path, "file larger than 8 GiB");
        goto fail;
      }
      char *p = realloc(text, 2 * cap + 1);
      if (!p) {
        rc = fail(err, errlen, TP_ENOMEM, path, "out of memory");
        goto fail;
      }
      text = p;
      cap *= 2;
    }
    int k = gzread(g, text + n, (unsigned)(cap - n > (1u << 30) ? (1u << 30) : cap - n));
    if (k < 0) {
      rc = fail(err, errlen, TP_EIO, path, "read or decompression error");
      goto fail;
    }
    if (k == 0) break;
    n += (size_t)k;
  }
  text[n] = 0;
  struct tok t = {text, text + n, 1};
  char *s, *e;
  long nv, nf, ne;
  if (next_tok(&t, &s, &e) || e - s != 3 || memcmp(s, "OFF", 3)) {
    rc = fail(err, errlen, TP_EOFF, path, "does not start with OFF");
    goto fail;
  }
  /* Each vertex needs at least 6 characters and each face 8: bound counts by the text size
   * before allocating anything. */
  if (tok_long(&t, 0, (long)(n / 6 + 1), &nv) || tok_long(&t, 0, (long)(n / 8 + 1), &nf) ||
      tok_long(&t, 0, LONG_MAX, &ne) || nv > INT_MAX / 3 || nf > INT_MAX / 3) {
    rc = fail(err, errlen, TP_EOFF, path, "invalid vertex/face/edge counts");
    goto fail;
  }
  out->nv = (int)nv;
  out->xyz = malloc((size_t)(3 * nv + 1) * sizeof(double));
  size_t tcap = (size_t)nf + 16;
  out->tri = malloc(3 * tcap * sizeof(int));
  if (!out->xyz || !out->tri) {
    rc = fail(err, errlen, TP_ENOMEM, path, "out of memory");
    goto fail;
  }
  for (long i = 0; i < 3 * nv; i++)
    if (tok_double(&t, &out->xyz[i])) {
      snprintf(msg, sizeof msg, "line %ld: bad or missing coordinate of vertex %ld", t.line, i / 3);
      rc = fail(err, errlen, TP_EOFF, path, msg);
      goto fail;
    }
  size_t nt = 0;
  for (long f = 0; f < nf; f++) {
    long k, v[3], first = 0, prev = 0;
    if (tok_long(&t, 3, 1 << 20, &k)) {
      snprintf(msg, sizeof msg, "line %ld: face %ld: bad corner count", t.line, f);
      rc = fail(err, errlen, TP_EOFF, path, msg);
      goto fail;
    }
    for (long c = 0; c < k; c++) {
      if (tok_long(&t, 0, nv - 1, &v[0])) {
        snprintf(msg, sizeof msg, "line %ld: face %ld: bad vertex index", t.line, f);
        rc = fail(err, errlen, TP_EOFF, path, msg);
        goto fail;
      }
      if (c == 0) first = v[0];
      if (c >= 2) { /* fan (first, prev, v) */
        if (nt == tcap) {
          int *p = realloc(out->tri, 3 * (tcap *= 2) * sizeof(int));
          if (!p) {
            rc = fail(err, errlen, TP_ENOMEM, path, "out of memory");
            goto fail;
          }
          out->tri = p;
        }
        if (nt >= (size_t)INT_MAX / 3) {
          rc = fail(err, errlen, TP_EOFF, path, "too many triangles");
          goto fail;
        }
        out->tri[3 * nt] = (int)first;
        out->tri[3 * nt + 1] = (int)prev;
        out->tri[3 * nt + 2] = (int)v[0];
        nt++;
      }
      prev = v[0];
    }
    /* optional colour values up to the end of the line */
    while (t.p < t.end && *t.p != '\n') t.p++;
  }
  out->nt = (int)nt;
  gzclose(g);
  free(text);
  return 0;
fail:
  gzclose(g);
  free(text);
  surface_free(out);
  return rc;
}

static int ends_gz(const char *p)
{
  size_t n = strlen(p);
  return n > 3 && strcmp(p + n - 3, ".gz") == 0;
}

int surf_write_off(const char *path, const struct surface *s, char *err, size_t errlen)
{
  int gz = ends_gz(path), ok = 1;
  gzFile g = NULL;
  FILE *f = NULL;
  if (gz) g = gzopen(path, "wb6");
  else f = fopen(path, "w");
  if (!g && !f) return fail(err, errlen, TP_EIO, path, strerror(errno));
  char line[128];
#define PUT(...)                                                                                   \
  do {                                                                                             \
    int k_ = snprintf(line, sizeof line, __VA_ARGS__);                                             \
    if (gz ? gzwrite(g, line, (unsigned)k_) != k_ : fwrite(line, 1, (size_t)k_, f) != (size_t)k_) \
      ok = 0;                                                                                      \
  } while (0)
  PUT("OFF\n%d %d 0\n", s->nv, s->nt);
  for (int i = 0; i < s->nv && ok; i++)
    PUT("%.17g %.17g %.17g\n", s->xyz[3 * i], s->xyz[3 * i + 1], s->xyz[3 * i + 2]);
  for (int i = 0; i < s->nt && ok; i++)
    PUT("3 %d %d %d\n", s->tri[3 * i], s->tri[3 * i + 1], s->tri[3 * i + 2]);
#undef PUT
  if (gz) ok = (gzclose(g) == Z_OK) && ok;
  else ok = (fclose(f) == 0) && ok;
  return ok ? 0 : fail(err, errlen, TP_EIO, path, "write failed");
}

/* ---- volume, area ---- */

static void bbox_center(const struct surface *s, double c[3])
{
  double lo[3] = {DBL_MAX, DBL_MAX, DBL_MAX}, hi[3] = {-DBL_MAX, -DBL_MAX, -DBL_MAX};
  for (int i = 0; i < s->nv; i++)
    for (int k = 0; k < 3; k++) {
      double x = s->xyz[3 * i + k];
      if (x < lo[k]) lo[k] = x;
      if (x > hi[k]) hi[k] = x;
    }
  for (int k = 0; k < 3; k++) c[k] = s->nv ? 0.5 * (lo[k] + hi[k]) : 0;
}

static double tri_vol6(const double *a, const double *b, const double *c, const double *o)
{
  double p[3], q[3], r[3];
  for (int k = 0; k < 3; k++) {
    p[k] = a[k] - o[k];
    q[k] = b[k] - o[k];
    r[k] = c[k] - o[k];
  }
  return p[0] * (q[1] * r[2] - q[2] * r[1]) + p[1] * (q[2] * r[0] - q[0] * r[2]) +
         p[2] * (q[0] * r[1] - q[1] * r[0]);
}

double surf_volume(const struct surface *s)
{
  double o[3], v = 0;
  bbox_center(s, o);
  for (int t = 0; t < s->nt; t++) {
    const int *f = s->tri + 3 * t;
    v += tri_vol6(s->xyz + 3 * f[0], s->xyz + 3 * f[1], s->xyz + 3 * f[2], o);
  }
  return v / 6.0;
}

static double tri_area(const double *a, const double *b, const double *c)
{
  double u[3], w[3];
  for (int k = 0; k < 3; k++) {
    u[k] = b[k] - a[k];
    w[k] = c[k] - a[k];
  }
  double x = u[1] * w[2] - u[2] * w[1], y = u[2] * w[0] - u[0] * w[2], z = u[0] * w[1] - u[1] * w[0];
  return 0.5 * sqrt(x * x + y * y + z * z);
}

double surf_area(const struct surface *s)
{
  double a = 0;
  for (int t = 0; t < s->nt; t++) {
    const int *f = s->tri + 3 * t;
    a += tri_area(s->xyz + 3 * f[0], s->xyz + 3 * f[1], s->xyz + 3 * f[2]);
  }
  return a;
}

/* ---- exact intersection tests ---- */

static int orient(const double *a, const double *b, const double *c, const double *d)
{
  double o = pred_orient3d(a, b, c, d);
  return (o > 0) - (o < 0);
}

/* A point off the plane of (non-degenerate) triangle abc, or -1 if abc is degenerate. */
static int apex(const double *a, const double *b, const double *c, double e[3])
{
  double u[3], w[3], n[3];
  for (int k = 0; k < 3; k++) {
    u[k] = b[k] - a[k];
    w[k] = c[k] - a[k];
  }
  n[0] = u[1] * w[2] - u[2] * w[1];
  n[1] = u[2] * w[0] - u[0] * w[2];
  n[2] = u[0] * w[1] - u[1] * w[0];
  double nl = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  double L = fabs(u[0]) + fabs(u[1]) + fabs(u[2]) + fabs(a[0]) + fabs(a[1]) + fabs(a[2]) + 1.0;
  if (nl > 0) {
    for (int k = 0; k < 3; k++) e[k] = a[k] + n[k] / nl * L;
    if (orient(a, b, c, e)) return 0;
  }
  for (int ax = 0; ax < 3; ax++) {
    for (int k = 0; k < 3; k++) e[k] = a[k] + (k == ax ? L : 0.0);
    if (orient(a, b, c, e)) return 0;
  }
  return -1;
}

static int degenerate(const double *a, const double *b, const double *c)
{
  double e[3];
  return apex(a, b, c, e) != 0;
}

/* collinear r lies on closed segment pq: inside its bounding box */
static int on_seg(const double *p, const double *q, const double *r)
{
  for (int k = 0; k < 3; k++)
    if (r[k] < fmin(p[k], q[k]) || r[k] > fmax(p[k], q[k])) return 0;
  return 1;
}

/* closed segments pq and rs in one plane, from the four sides: d1, d2 of r, s against line pq,
 * d3, d4 of p, q against line rs (each orient(.., .., x, e) with e the plane's apex) */
static int seg_seg_2d(int d1, int d2, int d3, int d4, const double *p, const double *q,
                      const double *r, const double *s)
{
  if (d1 * d2 < 0 && d3 * d4 < 0) return 1;
  if (d1 == 0 && on_seg(p, q, r)) return 1;
  if (d2 == 0 && on_seg(p, q, s)) return 1;
  if (d3 == 0 && on_seg(r, s, p)) return 1;
  if (d4 == 0 && on_seg(r, s, q)) return 1;
  return 0;
}

/* closed segment pq and (non-degenerate) triangle abc in one plane whose apex is e: an end inside
 * the triangle, or the segment meeting one of its edges. Each side is computed once: 9 orients at
 * most, where testing each end and each edge on its own took 19 (voxel surfaces are full of
 * coplanar neighbours, and the remesher tests millions of them) */
static int seg_tri_2d(const double *p, const double *q, const double *a, const double *b,
                      const double *c, const double *e)
{
  int tau = orient(a, b, c, e);
  int pa = orient(a, b, p, e), pb = orient(b, c, p, e), pc = orient(c, a, p, e);
  if (pa * tau >= 0 && pb * tau >= 0 && pc * tau >= 0) return 1;
  int qa = orient(a, b, q, e), qb = orient(b, c, q, e), qc = orient(c, a, q, e);
  if (qa * tau >= 0 && qb * tau >= 0 && qc * tau >= 0) return 1;
  int la = orient(p, q, a, e), lb = orient(p, q, b, e), lc = orient(p, q, c, e);
  return seg_seg_2d(la, lb, pa, qa, p, q, a, b) || seg_seg_2d(lb, lc, pb, qb, p, q, b, c) ||
         seg_seg_2d(lc, la, pc, qc, p, q, c, a);
}

int surf_seg_tri(const double *p, const double *q, const double *a, const double *b,
                 const double *c)
{
  int sp = orient(a, b, c, p), sq = orient(a, b, c, q);
  if (sp * sq > 0) return 0;
  if (sp == 0 && sq == 0) {
    double e[3];
    if (apex(a, b, c, e)) return 1; /* degenerate triangle: treat as meeting (conservative) */
    return seg_tri_2d(p, q, a, b, c, e);
  }
  int s1 = orient(p, q, a, b), s2 = orient(p, q, b, c), s3 = orient(p, q, c, a);
  return !((s1 > 0 || s2 > 0 || s3 > 0) && (s1 < 0 || s2 < 0 || s3 < 0));
}

int surf_tri_tri_v(const double *xyz, const int *t, const int *u)
{
  int si = -1, sj = -1, ns = 0, ti[3], uj[3];
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      if (t[i] == u[j]) {
        ti[ns] = i;
        uj[ns] = j;
        ns++;
        si = i;
        sj = j;
      }
  const double *A[3], *B[3];
  for (int i = 0; i < 3; i++) {
    A[i] = xyz + 3 * (size_t)t[i];
    B[i] = xyz + 3 * (size_t)u[i];
  }
  if (ns >= 3) return 1;
  /* a degenerate triangle needs no test of its own: surf_seg_tri reports it as meeting */
  if (ns == 0) {
    for (int i = 0; i < 3; i++)
      if (surf_seg_tri(A[i], A[(i + 1) % 3], B[0], B[1], B[2]) ||
          surf_seg_tri(B[i], B[(i + 1) % 3], A[0], A[1], A[2]))
        return 1;
    return 0;
  }
  if (ns == 1)
    return surf_seg_tri(A[(si + 1) % 3], A[(si + 2) % 3], B[0], B[1], B[2]) ||
           surf_seg_tri(B[(sj + 1) % 3], B[(sj + 2) % 3], A[0], A[1], A[2]);
  /* shared edge: the other corners c (of t) and d (of u) */
  const double *a = A[ti[0]], *b = A[ti[1]];
  const double *c = A[3 - ti[0] - ti[1]], *d = B[3 - uj[0] - uj[1]];
  if (orient(a, b, c, d)) return 0;
  double e[3];
  if (apex(a, b, c, e)) return 1;
  return orient(a, b, e, c) * orient(a, b, e, d) > 0;
}

int surf_tri_tri(const struct surface *s, int t, int u)
{
  return surf_tri_tri_v(s->xyz, s->tri + 3 * t, s->tri + 3 * u);
}

/* ---- uniform grid over triangles ---- */

struct grid {
  double lo[3], h; /* origin and cell size */
  int n[3];        /* cells per axis */
  int *start;      /* owned: n0*n1*n2+1 offsets into item */
  int *item;       /* owned: triangle ids */
};

static void grid_free(struct grid *g)
{
  free(g->start);
  free(g->item);
  g->start = g->item = NULL;
}

static void tri_box(const struct surface *s, int t, double lo[3], double hi[3])
{
  for (int k = 0; k < 3; k++) {
    lo[k] = DBL_MAX;
    hi[k] = -DBL_MAX;
  }
  for (int c = 0; c < 3; c++)
    for (int k = 0; k < 3; k++) {
      double x = s->xyz[3 * (size_t)s->tri[3 * t + c] + k];
      if (x < lo[k]) lo[k] = x;
      if (x > hi[k]) hi[k] = x;
    }
}

static int cell_of(const struct grid *g, double x, int k)
{
  double f = (x - g->lo[k]) / g->h;
  int i = f < 0 ? 0 : f >= g->n[k] ? g->n[k] - 1 : (int)f;
  return i;
}

static int grid_build(struct grid *g, const struct surface *s)
{
  double lo[3] = {DBL_MAX, DBL_MAX, DBL_MAX}, hi[3] = {-DBL_MAX, -DBL_MAX, -DBL_MAX}, el = 0;
  memset(g, 0, sizeof *g);
  for (int t = 0; t < s->nt; t++) {
    double a[3], b[3];
    tri_box(s, t, a, b);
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
      tri_box(s, t, a, b);
      for (int k = 0; k < 3; k++) {
        c0[k] = cell_of(g, a[k], k);
        c1[k] = cell_of(g, b[k], k);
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

/* ---- surf_check ---- */

struct hedge {
  int a, b; /* undirected key a < b */
  int t;    /* triangle */
  int k;    /* corner: the edge runs tri[k] -> tri[k+1] */
};

static int hedge_cmp(const void *x, const void *y)
{
  const struct hedge *p = x, *q = y;
  if (p->a != q->a) return p->a < q->a ? -1 : 1;
  if (p->b != q->b) return p->b < q->b ? -1 : 1;
  return (p->t > q->t) - (p->t < q->t);
}

static int uf_find(int *p, int x)
{
  while (p[x] != x) {
    p[x] = p[p[x]];
    x = p[x];
  }
  return x;
}

/* Winding number of closed component (triangles listed in ts[0..n)) about point x, through the
 * solid angle of each triangle (Van Oosterom & Strackee 1983, tan(omega/2) formula). */
static double winding(const struct surface *s, const int *ts, int n, const double *x)
{
  double w = 0;
  for (int i = 0; i < n; i++) {
    const int *f = s->tri + 3 * ts[i];
    double a[3], b[3], c[3];
    for (int k = 0; k < 3; k++) {
      a[k] = s->xyz[3 * (size_t)f[0] + k] - x[k];
      b[k] = s->xyz[3 * (size_t)f[1] + k] - x[k];
      c[k] = s->xyz[3 * (size_t)f[2] + k] - x[k];
    }
    double la = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    double lb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
    double lc = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
    double det = a[0] * (b[1] * c[2] - b[2] * c[1]) + a[1] * (b[2] * c[0] - b[0] * c[2]) +
                 a[2] * (b[0] * c[1] - b[1] * c[0]);
    double ab = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    double ac = a[0] * c[0] + a[1] * c[1] + a[2] * c[2];
    double bc = b[0] * c[0] + b[1] * c[1] + b[2] * c[2];
    w += 2.0 * atan2(det, la * lb * lc + ab * lc + ac * lb + bc * la);
  }
  return w / (4.0 * M_PI);
}

static long self_intersections(const struct surface *s, int *rc)
{
  struct grid g;
  long found = 0;
  double *box = malloc(6 * (size_t)s->nt * sizeof(double) + 1);
  *rc = box ? grid_build(&g, s) : TP_ENOMEM;
  if (*rc) {
    if (box) grid_free(&g);
    free(box);
    return 0;
  }
  for (int t = 0; t < s->nt; t++) tri_box(s, t, box + 6 * (size_t)t, box + 6 * (size_t)t + 3);
  size_t nc = (size_t)g.n[0] * g.n[1] * g.n[2];
  for (size_t c = 0; c < nc; c++) {
    int cx = (int)(c % (size_t)g.n[0]), cy = (int)(c / (size_t)g.n[0] % (size_t)g.n[1]),
        cz = (int)(c / ((size_t)g.n[0] * g.n[1]));
    for (int i = g.start[c]; i < g.start[c + 1]; i++) {
      int t = g.item[i];
      const double *tl = box + 6 * (size_t)t, *th = tl + 3;
      for (int j = i + 1; j < g.start[c + 1]; j++) {
        int u = g.item[j];
        const double *ul = box + 6 * (size_t)u, *uh = ul + 3;
        double m[3];
        int sep = 0;
        for (int k = 0; k < 3; k++) {
          if (tl[k] > uh[k] || ul[k] > th[k]) sep = 1;
          m[k] = fmax(tl[k], ul[k]);
        }
        if (sep) continue;
        if (cell_of(&g, m[0], 0) != cx || cell_of(&g, m[1], 1) != cy ||
            cell_of(&g, m[2], 2) != cz)
          continue;
        if (surf_tri_tri(s, t, u)) found++;
      }
    }
  }
  grid_free(&g);
  free(box);
  return found;
}

/* Parity of the number of times the ray from p along +x crosses triangles of components other
 * than c (the grid lists every triangle in each cell its box touches, so the ray's row of cells
 * holds every candidate). Floating point, with a margin: returns -1 when the ray passes too close
 * to an edge, a vertex or a triangle's plane to decide, and the caller tries another ray. */
static int ray_parity(const struct surface *s, const struct grid *g, const int *cid, int c,
                      const double *p, int *stamp, int mark)
{
  int cy = cell_of(g, p[1], 1), cz = cell_of(g, p[2], 2), cx = cell_of(g, p[0], 0), cross = 0;
  double scale = g->h * (g->n[0] + g->n[1] + g->n[2]) + fabs(p[0]) + fabs(p[1]) + fabs(p[2]);
  double eps = 1e-10 * scale * scale, xeps = 1e-10 * scale;
  for (int x = cx; x < g->n[0]; x++) {
    size_t cell = (size_t)x + (size_t)g->n[0] * ((size_t)cy + (size_t)g->n[1] * cz);
    for (int i = g->start[cell]; i < g->start[cell + 1]; i++) {
      int t = g->item[i];
      if (cid[t] == c || stamp[t] == mark) continue;
      stamp[t] = mark;
      const double *A = s->xyz + 3 * (size_t)s->tri[3 * (size_t)t],
                   *B = s->xyz + 3 * (size_t)s->tri[3 * (size_t)t + 1],
                   *C = s->xyz + 3 * (size_t)s->tri[3 * (size_t)t + 2];
      /* edge functions in the (y, z) plane */
      double e0 = (B[1] - A[1]) * (p[2] - A[2]) - (B[2] - A[2]) * (p[1] - A[1]);
      double e1 = (C[1] - B[1]) * (p[2] - B[2]) - (C[2] - B[2]) * (p[1] - B[1]);
      double e2 = (A[1] - C[1]) * (p[2] - C[2]) - (A[2] - C[2]) * (p[1] - C[1]);
      int pos = (e0 > eps) + (e1 > eps) + (e2 > eps), neg = (e0 < -eps) + (e1 < -eps) + (e2 < -eps);
      if (pos && neg) continue; /* clearly outside */
      if (pos + neg < 3) return -1; /* on an edge or vertex, or the triangle is edge-on */
      double w = e0 + e1 + e2;     /* barycentrics: e1/w at A, e2/w at B, e0/w at C */
      double xh = (e1 * A[0] + e2 * B[0] + e0 * C[0]) / w;
      if (fabs(xh - p[0]) <= xeps) return -1;
      if (xh > p[0]) cross++;
    }
  }
  return cross & 1;
}

/* surf_check, and when flip is not NULL, flip[t] = 1 for each triangle of an inward component */
static int check(const struct surface *s, struct surf_report *r, char *err, size_t errlen,
                 uint8_t *flip)
{
  struct hedge *h = NULL;
  int *nbr = NULL, *cyc = NULL, *uf = NULL, *vseen = NULL, *order = NULL, *cstart = NULL;
  uint8_t *seen = NULL;
  double *cvol = NULL;
  int rc = 0;
  memset(r, 0, sizeof *r);
  r->nt = s->nt;
  r->self_intersections = -1;
  size_t nt = (size_t)s->nt, ne3 = 3 * nt;
  if (s->nt <= 0) {
    snprintf(err, errlen, "surface has no triangles");
    return TP_ESURFACE;
  }
  for (size_t t = 0; t < nt; t++) {
    const int *f = s->tri + 3 * t;
    int bad = 0;
    for (int k = 0; k < 3; k++)
      if (f[k] < 0 || f[k] >= s->nv) bad = 1;
    if (!bad && (f[0] == f[1] || f[1] == f[2] || f[0] == f[2])) bad = 1;
    if (bad) r->bad_index++;
    else if (degenerate(s->xyz + 3 * (size_t)f[0], s->xyz + 3 * (size_t)f[1],
                        s->xyz + 3 * (size_t)f[2]))
      r->degenerate++;
  }
  if (r->bad_index) {
    snprintf(err, errlen, "%ld triangles with invalid or repeated vertex indices", r->bad_index);
    return TP_ESURFACE;
  }
  h = malloc(ne3 * sizeof *h);
  nbr = malloc(ne3 * sizeof *nbr);
  cyc = calloc((size_t)s->nv + 1, sizeof *cyc);
  uf = malloc(nt * sizeof *uf);
  vseen = malloc(((size_t)s->nv + 1) * sizeof *vseen);
  seen = calloc(ne3 + 1, 1);
  if (!h || !nbr || !cyc || !uf || !vseen || !seen) {
    rc = TP_ENOMEM;
    goto fail;
  }
  for (size_t t = 0; t < nt; t++)
    for (int k = 0; k < 3; k++) {
      int a = s->tri[3 * t + k], b = s->tri[3 * t + (k + 1) % 3];
      struct hedge e = {a < b ? a : b, a < b ? b : a, (int)t, k};
      h[3 * t + k] = e;
      nbr[3 * t + k] = -1;
    }
  qsort(h, ne3, sizeof *h, hedge_cmp);
  for (size_t i = 0; i < ne3;) {
    size_t j = i;
    while (j < ne3 && h[j].a == h[i].a && h[j].b == h[i].b) j++;
    r->edges++;
    if (j - i == 1) r->open_edges++;
    else if (j - i > 2) r->nonmanifold_edges++;
    else {
      int d0 = s->tri[3 * h[i].t + h[i].k], d1 = s->tri[3 * h[i + 1].t + h[i + 1].k];
      if (d0 == d1) r->inconsistent_edges++;
      else {
        nbr[3 * h[i].t + h[i].k] = h[i + 1].t;
        nbr[3 * h[i + 1].t + h[i + 1].k] = h[i].t;
      }
    }
    i = j;
  }
  free(h);
  h = NULL;
  /* vertices used */
  for (int v = 0; v < s->nv; v++) vseen[v] = 0;
  for (size_t i = 0; i < ne3; i++) vseen[s->tri[i]] = 1;
  for (int v = 0; v < s->nv; v++) r->nv += vseen[v];
  r->euler = r->nv - (int)r->edges + s->nt;
  if (r->open_edges || r->nonmanifold_edges || r->inconsistent_edges) {
    snprintf(err, errlen, "%ld open, %ld non-manifold and %ld inconsistently oriented edges",
             r->open_edges, r->nonmanifold_edges, r->inconsistent_edges);
    rc = TP_ESURFACE;
    goto fail;
  }
  /* fans around each vertex: corner (t,k) -> corner of vertex tri[k] in nbr across edge k */
  for (size_t c = 0; c < ne3; c++) {
    if (seen[c]) continue;
    int v = s->tri[c];
    cyc[v]++;
    size_t x = c;
    while (!seen[x]) {
      seen[x] = 1;
      int t2 = nbr[x];
      size_t y = 3 * (size_t)t2;
      while (s->tri[y] != v) y++;
      x = y;
    }
  }
  for (int v = 0; v < s->nv; v++)
    if (cyc[v] > 1) r->nonmanifold_vertices++;
  if (r->nonmanifold_vertices) {
    snprintf(err, errlen, "%ld vertices where two or more fans touch", r->nonmanifold_vertices);
    rc = TP_ESURFACE;
    goto fail;
  }
  if (r->degenerate) {
    snprintf(err, errlen, "%ld degenerate (collinear) triangles", r->degenerate);
    rc = TP_ESURFACE;
    goto fail;
  }
  /* components */
  for (size_t t = 0; t < nt; t++) uf[t] = (int)t;
  for (size_t c = 0; c < ne3; c++) {
    int a = uf_find(uf, (int)(c / 3)), b = uf_find(uf, nbr[c]);
    if (a != b) uf[a < b ? b : a] = a < b ? a : b;
  }
  int nc = 0;
  for (size_t t = 0; t < nt; t++) {
    int root = uf_find(uf, (int)t);
    if (root == (int)t) nc++;
  }
  r->components = nc;
  /* component ids 0..nc-1, triangles grouped by component */
  free(cyc); /* the fan counts are no longer needed */
  cyc = NULL;
  int *cid = malloc(nt * sizeof *cid);
  order = malloc(nt * sizeof *order);
  cstart = calloc((size_t)nc + 1, sizeof *cstart);
  cvol = calloc((size_t)nc + 1, sizeof *cvol);
  if (!cid || !order || !cstart || !cvol) {
    free(cid);
    rc = TP_ENOMEM;
    goto fail;
  }
  {
    int next = 0;
    for (size_t t = 0; t < nt; t++) cid[t] = -1;
    for (size_t t = 0; t < nt; t++) {
      int root = uf_find(uf, (int)t);
      if (cid[root] < 0) cid[root] = next++;
      cid[t] = cid[root];
    }
    for (size_t t = 0; t < nt; t++) cstart[cid[t] + 1]++;
    for (int c = 0; c < nc; c++) cstart[c + 1] += cstart[c];
    int *fill = uf; /* reuse */
    for (int c = 0; c < nc; c++) fill[c] = cstart[c];
    for (size_t t = 0; t < nt; t++) order[fill[cid[t]]++] = (int)t;
    /* genus: per component chi = V - E + F with E = 3F/2 */
    for (int v = 0; v < s->nv; v++) vseen[v] = -1;
    long gsum = 0;
    for (int c = 0; c < nc; c++) {
      long V = 0, F = cstart[c + 1] - cstart[c];
      for (int i = cstart[c]; i < cstart[c + 1]; i++)
        for (int k = 0; k < 3; k++) {
          int v = s->tri[3 * (size_t)order[i] + k];
          if (vseen[v] != c) {
            vseen[v] = c;
            V++;
          }
        }
      long chi = V - 3 * F / 2 + F;
      gsum += (2 - chi) / 2;
    }
    r->genus = (int)gsum;
  }
  r->area = surf_area(s);
  r->volume = surf_volume(s);
  /* self-intersection */
  r->self_intersections = self_intersections(s, &rc);
  if (rc) {
    free(cid);
    goto fail;
  }
  /* orientation per component: signed volume against nesting depth */
  {
    double o[3];
    bbox_center(s, o);
    double (*blo)[3] = malloc((size_t)nc * sizeof *blo), (*bhi)[3] = malloc((size_t)nc * sizeof *bhi);
    if (!blo || !bhi) {
      free(blo);
      free(bhi);
      free(cid);
      rc = TP_ENOMEM;
      goto fail;
    }
    for (int c = 0; c < nc; c++) {
      for (int k = 0; k < 3; k++) {
        blo[c][k] = DBL_MAX;
        bhi[c][k] = -DBL_MAX;
      }
      for (int i = cstart[c]; i < cstart[c + 1]; i++) {
        const int *f = s->tri + 3 * (size_t)order[i];
        cvol[c] += tri_vol6(s->xyz + 3 * (size_t)f[0], s->xyz + 3 * (size_t)f[1],
                            s->xyz + 3 * (size_t)f[2], o);
        for (int q = 0; q < 3; q++)
          for (int k = 0; k < 3; k++) {
            double x = s->xyz[3 * (size_t)f[q] + k];
            if (x < blo[c][k]) blo[c][k] = x;
            if (x > bhi[c][k]) bhi[c][k] = x;
          }
      }
    }
    struct grid g;
    int *stamp = calloc(nt, sizeof *stamp), mark = 0;
    int grc = stamp ? grid_build(&g, s) : TP_ENOMEM;
    if (grc) {
      if (stamp) grid_free(&g);
      free(stamp);
      free(blo);
      free(bhi);
      free(cid);
      rc = TP_ENOMEM;
      goto fail;
    }
    for (int c = 0; c < nc; c++) {
      int depth = 0, maybe = 0;
      for (int d = 0; d < nc && !maybe; d++) {
        if (d == c) continue;
        int inside_box = 1;
        for (int k = 0; k < 3; k++)
          if (blo[c][k] < blo[d][k] || bhi[c][k] > bhi[d][k]) inside_box = 0;
        maybe = inside_box;
      }
      if (maybe) {
        /* rays from triangle centroids of c; the winding number if every ray is degenerate */
        int par = -1, n = cstart[c + 1] - cstart[c];
        for (int tr = 0; tr < 16 && par < 0; tr++) {
          const int *f = s->tri + 3 * (size_t)order[cstart[c] + (int)((long)tr * 7919 % n)];
          double p[3];
          for (int k = 0; k < 3; k++)
            p[k] = (s->xyz[3 * (size_t)f[0] + k] + 2 * s->xyz[3 * (size_t)f[1] + k] +
                    4 * s->xyz[3 * (size_t)f[2] + k]) / 7;
          par = ray_parity(s, &g, cid, c, p, stamp, ++mark);
        }
        if (par >= 0) depth = par;
        else {
          const double *x = s->xyz + 3 * (size_t)s->tri[3 * (size_t)order[cstart[c]]];
          for (int d = 0; d < nc; d++) {
            if (d == c) continue;
            double w = winding(s, order + cstart[d], cstart[d + 1] - cstart[d], x);
            if (fabs(w) > 0.5) depth++;
          }
        }
      }
      if ((cvol[c] > 0) != (depth % 2 == 0)) {
        r->inward_components++;
        if (flip)
          for (int i = cstart[c]; i < cstart[c + 1]; i++) flip[order[i]] = 1;
      }
    }
    grid_free(&g);
    free(stamp);
    free(blo);
    free(bhi);
  }
  free(cid);
  if (r->self_intersections > 0) {
    snprintf(err, errlen, "%ld pairs of triangles intersect", r->self_intersections);
    rc = TP_ESELFX;
  } else if (r->inward_components) {
    snprintf(err, errlen, "%d of %d components face inward", r->inward_components, nc);
    rc = TP_ESURFACE;
  }

fail:
  if (rc == TP_ENOMEM) snprintf(err, errlen, "out of memory");
  free(h);
  free(nbr);
  free(cyc);
  free(uf);
  free(vseen);
  free(seen);
  free(order);
  free(cstart);
  free(cvol);
  return rc;
}

int surf_check(const struct surface *s, struct surf_report *r, char *err, size_t errlen)
{
  return check(s, r, err, errlen, NULL);
}

int surf_orient_outward(struct surface *s, int *flipped, char *err, size_t errlen)
{
  struct surf_report r;
  uint8_t *flip = calloc((size_t)(s->nt > 0 ? s->nt : 1), 1);
  *flipped = 0;
  if (!flip) {
    snprintf(err, errlen, "out of memory");
    return TP_ENOMEM;
  }
  int rc = check(s, &r, err, errlen, flip);
  if (rc == 0 || (rc == TP_ESURFACE && r.inward_components > 0 && r.self_intersections == 0)) {
    for (int t = 0; t < s->nt; t++)
      if (flip[t]) {
        int x = s->tri[3 * (size_t)t + 1];
        s->tri[3 * (size_t)t + 1] = s->tri[3 * (size_t)t + 2];
        s->tri[3 * (size_t)t + 2] = x;
      }
    *flipped = r.inward_components;
    rc = 0;
  }
  free(flip);
  return rc;
}

/* ---- Hausdorff ---- */

static double grid_closest(const struct grid *g, const struct surface *s, const double *p,
                           double *qbest, int *tbest)
{
  int c0[3];
  for (int k = 0; k < 3; k++) c0[k] = cell_of(g, p[k], k);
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

static double grid_dist(const struct grid *g, const struct surface *s, const double *p)
{
  return grid_closest(g, s, p, NULL, NULL);
}

struct surf_locator {
  struct grid g;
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

int surf_locator_new(const struct surface *s, struct surf_locator **out)
{
  *out = NULL;
  if (s->nt <= 0) return TP_EINVAL;
  struct surf_locator *l = calloc(1, sizeof *l);
  if (!l) return TP_ENOMEM;
  int rc = grid_build(&l->g, s);
  l->box = malloc(6 * (size_t)s->nt * sizeof(double));
  if (rc || !l->box) {
    grid_free(&l->g);
    free(l->box);
    free(l);
    return rc ? rc : TP_ENOMEM;
  }
  for (int t = 0; t < s->nt; t++) tri_box(s, t, l->box + 6 * (size_t)t, l->box + 6 * (size_t)t + 3);
  l->s = s;
  *out = l;
  return 0;
}

void surf_locator_free(struct surf_locator *l)
{
  if (!l) return;
  grid_free(&l->g);
  free(l->box);
  free(l);
}

double surf_locator_closest(const struct surf_locator *l, const double *p, double *q, int *tri)
{
  return grid_closest(&l->g, l->s, p, q, tri);
}

int surf_locator_within(const struct surf_locator *l, const double *p, double maxd)
{
  const struct grid *g = &l->g;
  const struct surface *s = l->s;
  double x[3], m2 = maxd * maxd;
  int c[3];
  for (int k = 0; k < 3; k++) c[k] = cell_of(g, p[k], k);
  /* the point's own cell first (almost always decides), then the others within maxd */
  for (int pass = 0; pass < 2; pass++) {
    int c0[3], c1[3];
    for (int k = 0; k < 3; k++) {
      c0[k] = pass ? cell_of(g, p[k] - maxd, k) : c[k];
      c1[k] = pass ? cell_of(g, p[k] + maxd, k) : c[k];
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

double surf_locator_closest_within(const struct surf_locator *l, const double *p, double maxd,
                                   double *q, int *tri)
{
  const struct grid *g = &l->g;
  const struct surface *s = l->s;
  int c0[3], c1[3];
  for (int k = 0; k < 3; k++) {
    c0[k] = cell_of(g, p[k] - maxd, k);
    c1[k] = cell_of(g, p[k] + maxd, k);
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

int surf_hausdorff1(const struct surface *a, const struct surface *b, double *d)
{
  struct grid g;
  *d = 0;
  if (a->nt <= 0 || b->nt <= 0) return TP_EINVAL;
  int rc = grid_build(&g, b);
  if (rc) {
    grid_free(&g);
    return rc;
  }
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
      double x = grid_dist(&g, b, q);
      if (x > m) m = x;
    }
  }
  grid_free(&g);
  *d = m;
  return 0;
}

int surf_hausdorff(const struct surface *a, const struct surface *b, double *d)
{
  double x, y;
  int rc = surf_hausdorff1(a, b, &x);
  if (!rc) rc = surf_hausdorff1(b, a, &y);
  *d = rc ? 0 : fmax(x, y);
  return rc;
}
