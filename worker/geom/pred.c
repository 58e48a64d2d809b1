/* pred: exact orient3d / insphere (see pred.h). Expansion arithmetic after Shewchuk (1997):
 * an expansion is a sum of nonoverlapping doubles, stored smallest first; Two-Sum and Two-Product
 * (Dekker's split, no FMA) are exact, so sums and scalings of expansions are exact too.
 *
 * DESIGN. Each predicate first evaluates its determinant in doubles and compares it with Shewchuk's
 * stage-A error bound (o3derrboundA, isperrboundA times the permanent); almost every call ends
 * there. Otherwise the coordinate differences are formed exactly as two-term expansions (one term
 * when the subtraction was exact, which is the case for grid points) and the determinant is
 * expanded exactly with variable-length buffers sized from the actual lengths, so the degenerate
 * inputs the mesher sees most (voxel grids) cost a few hundred flops, not the worst case. */
#include "pred.h"

#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <string.h>
#include <stdio.h>
#include <stdlib.h>

struct pred_stats pred_stats;

#define EPS (0x1p-53)
#define SPLITTER 134217729.0 /* 2^27 + 1 */
static const double o3derrboundA = PRED__O3D_A;
static const double isperrboundA = PRED__ISP_A;

static inline void two_sum(double a, double b, double *x, double *y)
{
  double s = a + b, bv = s - a, av = s - bv;
  *x = s;
  *y = (a - av) + (b - bv);
}
static inline void two_diff(double a, double b, double *x, double *y)
{
  double s = a - b, bv = a - s, av = s + bv;
  *x = s;
  *y = (a - av) + (bv - b);
}
static inline void split(double a, double *hi, double *lo)
{
  double c = SPLITTER * a, big = c - a;
  *hi = c - big;
  *lo = a - *hi;
}
static inline void two_product(double a, double b, double *x, double *y)
{
  double p = a * b, ahi, alo, bhi, blo;
  split(a, &ahi, &alo);
  split(b, &bhi, &blo);
  double e1 = p - ahi * bhi, e2 = e1 - alo * bhi, e3 = e2 - ahi * blo;
  *x = p;
  *y = alo * blo - e3;
}

/* h = e + f, zero-eliminating (Shewchuk's fast_expansion_sum_zeroelim); h has room for elen+flen */
static int x_sum(int elen, const double *e, int flen, const double *f, double *h)
{
  if (elen == 0) {
    for (int i = 0; i < flen; i++)
      h[i] = f[i];
    return flen;
  }
  if (flen == 0) {
    for (int i = 0; i < elen; i++)
      h[i] = e[i];
    return elen;
  }
  double Q, Qn, hh, en = e[0], fn = f[0];
  int ei = 0, fi = 0, hi = 0;
  if ((fn > en) == (fn > -en)) {
    Q = en;
    en = ++ei < elen ? e[ei] : 0;
  } else {
    Q = fn;
    fn = ++fi < flen ? f[fi] : 0;
  }
  if (ei < elen && fi < flen) {
    if ((fn > en) == (fn > -en)) {
      double x = en + Q, bv = x - en;
      hh = Q - bv;
      Qn = x;
      en = ++ei < elen ? e[ei] : 0;
    } else {
      double x = fn + Q, bv = x - fn;
      hh = Q - bv;
      Qn = x;
      fn = ++fi < flen ? f[fi] : 0;
    }
    Q = Qn;
    if (hh != 0.0) h[hi++] = hh;
    while (ei < elen && fi < flen) {
      if ((fn > en) == (fn > -en)) {
        two_sum(Q, en, &Qn, &hh);
        en = ++ei < elen ? e[ei] : 0;
      } else {
        two_sum(Q, fn, &Qn, &hh);
        fn = ++fi < flen ? f[fi] : 0;
      }
      Q = Qn;
      if (hh != 0.0) h[hi++] = hh;
    }
  }
  while (ei < elen) {
    two_sum(Q, en, &Qn, &hh);
    en = ++ei < elen ? e[ei] : 0;
    Q = Qn;
    if (hh != 0.0) h[hi++] = hh;
  }
  while (fi < flen) {
    two_sum(Q, fn, &Qn, &hh);
    fn = ++fi < flen ? f[fi] : 0;
    Q = Qn;
    if (hh != 0.0) h[hi++] = hh;
  }
  if (Q != 0.0 || hi == 0) h[hi++] = Q;
  if (hi == 1 && h[0] == 0.0) return 0;
  return hi;
}

/* h = b * e, zero-eliminating; h has room for 2*elen */
static int x_scale(int elen, const double *e, double b, double *h)
{
  double Q, hh, p1, p0, sum;
  int hi = 0;
  if (elen == 0 || b == 0.0) return 0;
  two_product(e[0], b, &Q, &hh);
  if (hh != 0.0) h[hi++] = hh;
  for (int i = 1; i < elen; i++) {
    two_product(e[i], b, &p1, &p0);
    two_sum(Q, p0, &sum, &hh);
    if (hh != 0.0) h[hi++] = hh;
    double s2 = p1 + sum, bv = s2 - p1;
    hh = sum - bv; /* fast two-sum: |p1| >= |sum| */
    Q = s2;
    if (hh != 0.0) h[hi++] = hh;
  }
  if (Q != 0.0 || hi == 0) h[hi++] = Q;
  if (hi == 1 && h[0] == 0.0) return 0;
  return hi;
}

/* h = e * f; h has room for 2*elen*flen */
static int x_mul(int elen, const double *e, int flen, const double *f, double *h)
{
  if (elen == 0 || flen == 0) return 0;
  if (elen < flen) { /* scale the longer one by the shorter's terms */
    const double *t = e;
    e = f;
    f = t;
    int tl = elen;
    elen = flen;
    flen = tl;
  }
  double tmp[2 * elen], acc[2 * elen * flen], *a = acc, *b = h;
  int alen = 0;
  for (int j = 0; j < flen; j++) {
    int tl = x_scale(elen, e, f[j], tmp);
    int nl = x_sum(alen, a, tl, tmp, b);
    double *s = a;
    a = b;
    b = s;
    alen = nl;
  }
  if (a != h)
    for (int i = 0; i < alen; i++)
      h[i] = a[i];
  return alen;
}

static int x_neg(int elen, double *e)
{
  for (int i = 0; i < elen; i++)
    e[i] = -e[i];
  return elen;
}

/* exact difference a - b as an expansion of 1 or 2 terms */
static int x_diff(double a, double b, double *h)
{
  double x, y;
  two_diff(a, b, &x, &y);
  int n = 0;
  if (y != 0.0) h[n++] = y;
  if (x != 0.0) h[n++] = x;
  return n;
}

/* 2x2 minor p*q - r*s of small expansions (each at most 2 terms): at most 16 terms */
static int x_minor2(int pl, const double *p, int ql, const double *q, int rl, const double *r,
                    int sl, const double *s, double *h)
{
  double u[8], v[8];
  int ul = x_mul(pl, p, ql, q, u), vl = x_mul(rl, r, sl, s, v);
  x_neg(vl, v);
  return x_sum(ul, u, vl, v, h);
}

/* 3x3 determinant of rows (x0 y0 z0; x1 y1 z1; x2 y2 z2), entries expansions of <= 2 terms:
 * z-coefficients along the last column, at most 192 terms */
static int x_det3(int l[9], double d[9][2], double *h)
{
  double m01[16], m02[16], m12[16], t0[64], t1[64], t2[64], s[128];
  /* rows i,j minor on columns x,y: xi*yj - xj*yi */
  int a = x_minor2(l[0], d[0], l[4], d[4], l[3], d[3], l[1], d[1], m01); /* r0,r1 */
  int b = x_minor2(l[0], d[0], l[7], d[7], l[6], d[6], l[1], d[1], m02); /* r0,r2 */
  int c = x_minor2(l[3], d[3], l[7], d[7], l[6], d[6], l[4], d[4], m12); /* r1,r2 */
  int n0 = x_mul(l[8], d[8], a, m01, t0);                                /* z2 * m01 */
  int n1 = x_mul(l[5], d[5], b, m02, t1);                                /* z1 * m02 */
  int n2 = x_mul(l[2], d[2], c, m12, t2);                                /* z0 * m12 */
  x_neg(n1, t1);
  int ns = x_sum(n0, t0, n1, t1, s);
  return x_sum(ns, s, n2, t2, h);
}

/* Fast exact path for the commonest degenerate input, points on a fine dyadic grid: integers
 * (benchmark grids), or multiples of 1/2, 1/4, ... (marching-tetrahedra vertices are midpoints
 * of voxel-centre edges: the shared surfaces are multiples of 0.5 mm). When every difference
 * p - o is exact (two_diff's tail is 0) and is an integer times 2^-s, s <= 16, the scaled
 * differences are integers and the determinant of the scaled integers fits in 128 bits (orient
 * entries below 2^30: < 2^93; insphere entries below 2^21: < 2^111); scaling every difference by
 * 2^s multiplies the determinant by a positive power of two, so its sign is the true one.
 * The tail test matters: a rounded difference can be an integer when the true one is not (the
 * doubles 1.1 - 0.1 differ by 1 + 8.3e-17, which rounds to 1), and a determinant of rounded
 * differences can then be 0 where the true one is not (tests/unit/worker_pred.c has such a tet). */
typedef __int128 i128;
#define SMALLINT(x) (fabs(x) < 1048576.0 && (x) == (double)(int32_t)(x))

/* binary digits after the point of x (a finite double): 0 for integers, 1 for odd halves ...;
 * read off the bits (frexp and ldexp are library calls, and this runs on every exact test) */
static inline int frac_bits(double x)
{
  uint64_t b;
  memcpy(&b, &x, sizeof b);
  int ex = (int)((b >> 52) & 0x7ff);
  uint64_t m = b & 0xfffffffffffffull;
  if (ex == 0) return m ? 1 << 20 : 0; /* zero, or subnormal: not on a grid worth the path */
  m |= 1ull << 52;                      /* x = m 2^(ex - 1075) */
  int f = 1075 - ex - __builtin_ctzll(m);
  return f > 0 ? f : 0;
}

/* w[3i+k] = (p[i][k] - o[k]) 2^s as integers, all below `bound` in magnitude; 0 when a
 * difference is inexact, needs s > 16, or is too large: then the expansion path decides */
static int dyadic_diffs(const double *const *p, int np, const double *o, double bound, int64_t *w)
{
  /* first the cheapest case, integer coordinates below 2^20 (benchmark grids): their
   * differences are exact integers below 2^21, within both bounds' use below */
  int ints = 1;
  for (int k = 0; k < 3 && ints; k++)
    ints = SMALLINT(o[k]);
  for (int i = 0; i < np && ints; i++)
    for (int k = 0; k < 3 && ints; k++)
      ints = SMALLINT(p[i][k]);
  if (ints) {
    for (int i = 0; i < np; i++)
      for (int k = 0; k < 3; k++)
        w[3 * i + k] = (int64_t)p[i][k] - (int64_t)o[k];
    return 1;
  }
  double u[12];
  int s = 0;
  for (int i = 0; i < np; i++)
    for (int k = 0; k < 3; k++) {
      double x, y;
      two_diff(p[i][k], o[k], &x, &y);
      if (y != 0.0 || !(fabs(x) < bound)) return 0;
      int f = frac_bits(x);
      if (f > s) s = f;
      u[3 * i + k] = x;
    }
  if (s > 16) return 0;
  const double scale = (double)(1u << s); /* exact, and so is every product below */
  for (int j = 0; j < 3 * np; j++) {
    double v = u[j] * scale;
    if (!(fabs(v) < bound)) return 0;
    w[j] = (int64_t)v;
  }
  return 1;
}

static double orient3d_exact(const double *a, const double *b, const double *c, const double *d)
{
  /* four points in one plane x_k = const are coplanar, exactly: surfaces made from voxels are
   * full of such planes (a point projected onto a triangle in one keeps its coordinate exactly),
   * and their zero would otherwise come out of the full expansion (the remesher on the spleen
   * mask: 9.2 M such calls, 16 % of its time) */
  for (int k = 0; k < 3; k++)
    if (a[k] == b[k] && a[k] == c[k] && a[k] == d[k]) return 0.0;
  {
    const double *p[3] = {b, c, d};
    int64_t w[9];
    if (dyadic_diffs(p, 3, a, 0x1p30, w)) { /* products < 2^60 in int64, the sum < 2^93 */
      i128 det = (i128)w[0] * (w[4] * w[8] - w[5] * w[7]) -
                 (i128)w[1] * (w[3] * w[8] - w[5] * w[6]) +
                 (i128)w[2] * (w[3] * w[7] - w[4] * w[6]);
      return det > 0 ? 1.0 : det < 0 ? -1.0 : 0.0;
    }
  }
  int l[9];
  double e[9][2], h[192];
  for (int k = 0; k < 3; k++) {
    l[k] = x_diff(b[k], a[k], e[k]);
    l[3 + k] = x_diff(c[k], a[k], e[3 + k]);
    l[6 + k] = x_diff(d[k], a[k], e[6 + k]);
  }
  pred_stats.orient_exact++;
  int n = x_det3(l, e, h);
  return n ? h[n - 1] : 0.0;
}

static double orient3d_perm(const double a[3], const double b[3], const double c[3],
                            const double d[3]);

double pred_orient3d(const double a[3], const double b[3], const double c[3], const double d[3])
{
  double s = pred__orient3d_semi(a, b, c, d);
  return s != 0.0 ? s : orient3d_perm(a, b, c, d);
}

static double orient3d_perm(const double a[3], const double b[3], const double c[3],
                            const double d[3])
{
  double bx = b[0] - a[0], by = b[1] - a[1], bz = b[2] - a[2];
  double cx = c[0] - a[0], cy = c[1] - a[1], cz = c[2] - a[2];
  double dx = d[0] - a[0], dy = d[1] - a[1], dz = d[2] - a[2];
  double cydz = cy * dz, czdy = cz * dy, czdx = cz * dx, cxdz = cx * dz, cxdy = cx * dy,
         cydx = cy * dx;
  double det = bx * (cydz - czdy) + by * (czdx - cxdz) + bz * (cxdy - cydx);
  double perm = (fabs(cydz) + fabs(czdy)) * fabs(bx) + (fabs(czdx) + fabs(cxdz)) * fabs(by) +
                (fabs(cxdy) + fabs(cydx)) * fabs(bz);
  double bound = o3derrboundA * perm;
  if (det > bound || -det > bound) return det;
  return orient3d_exact(a, b, c, d);
}

/* Exact insphere: rows (A, |A|^2) with A = a - e etc.; expanded along the lift column:
 * det4 = -|A|^2 M(bcd) + |B|^2 M(acd) - |C|^2 M(abd) + |D|^2 M(abc), M the 3x3 of the differences.
 * Our sign: positive inside for positively oriented abcd, which is -det4 of that layout. */
/* Scratch of the exact insphere: worst case 4 * 2*24*192 terms per sum (two sums in turn) and one
 * product of 2*24*192 terms, 0.6 MB: too large for small thread stacks, and as a _Thread_local
 * array it was zeroed at every start of every worker command and every thread (glibc's static
 * TLS), though the exact path is rare. So it is allocated on first use, once per thread, and
 * freed when the thread ends (the key's destructor). Allocation failure aborts: a predicate has
 * no error to return, and 0.6 MB failing means the process is out of memory anyway. */
#define ACC_TERMS (4 * 2 * 24 * 192)
static pthread_key_t acc_key;
static pthread_once_t acc_once = PTHREAD_ONCE_INIT;
static void acc_key_make(void) { (void)pthread_key_create(&acc_key, free); }
static double (*acc_scratch(void))[ACC_TERMS]
{
  (void)pthread_once(&acc_once, acc_key_make);
  double(*b)[ACC_TERMS] = pthread_getspecific(acc_key);
  if (!b) {
    b = malloc(3 * sizeof *b); /* acc[0], acc[1], then t (only its first 2*24*192 used) */
    if (!b || pthread_setspecific(acc_key, b) != 0) {
      fputs("tetrapacs-worker: out of memory in the exact insphere predicate\n", stderr);
      abort();
    }
  }
  return b;
}

static double insphere_exact(const double *a, const double *b, const double *c, const double *d,
                             const double *e)
{
  const double *p[4] = {a, b, c, d};
  {
    int64_t w[4][3];
    if (dyadic_diffs(p, 4, e, 0x1p21, &w[0][0])) {
      i128 det = 0;
      for (int i = 0; i < 4; i++) {
        int64_t r[3][3];
        for (int rr = 0, j = 0; j < 4; j++) {
          if (j == i) continue;
          for (int k = 0; k < 3; k++)
            r[rr][k] = w[j][k];
          rr++;
        }
        i128 minor = (i128)r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1]) -
                     (i128)r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0]) +
                     (i128)r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        int64_t lift = w[i][0] * w[i][0] + w[i][1] * w[i][1] + w[i][2] * w[i][2];
        i128 cof = lift * minor;
        det += (i & 1) ? -cof : cof; /* minus the cofactor sign (-1)^(i+3) */
      }
      pred_stats.insphere_exact++;
      return det > 0 ? 1.0 : det < 0 ? -1.0 : 0.0;
    }
  }
  int l[4][3];
  double x[4][3][2];
  for (int i = 0; i < 4; i++)
    for (int k = 0; k < 3; k++)
      l[i][k] = x_diff(p[i][k], e[k], x[i][k]);
  pred_stats.insphere_exact++;
  double(*acc)[ACC_TERMS] = acc_scratch();
  double *t = acc[2];
  int alen = 0, cur = 0;
  for (int i = 0; i < 4; i++) {
    /* lift of point i: exact sum of squares */
    double sq[3][8], s01[16], lift[24];
    int sl[3];
    for (int k = 0; k < 3; k++)
      sl[k] = x_mul(l[i][k], x[i][k], l[i][k], x[i][k], sq[k]);
    int n01 = x_sum(sl[0], sq[0], sl[1], sq[1], s01);
    int nl = x_sum(n01, s01, sl[2], sq[2], lift);
    /* 3x3 minor of the other three rows, in order */
    int ll[9];
    double dd[9][2];
    for (int r = 0, j = 0; j < 4; j++) {
      if (j == i) continue;
      for (int k = 0; k < 3; k++) {
        ll[3 * r + k] = l[j][k];
        dd[3 * r + k][0] = x[j][k][0];
        dd[3 * r + k][1] = x[j][k][1];
      }
      r++;
    }
    double m[192];
    int ml = x_det3(ll, dd, m);
    int tl = x_mul(nl, lift, ml, m, t);
    /* cofactor sign along column 4 of a 4x4: (-1)^(i+4+1) -> i=0:-, 1:+, 2:-, 3:+ ; ours negates */
    if (i == 1 || i == 3) x_neg(tl, t);
    alen = x_sum(alen, acc[cur], tl, t, acc[cur ^ 1]);
    cur ^= 1;
  }
  return alen ? acc[cur][alen - 1] : 0.0;
}

static double insphere_perm(const double a[3], const double b[3], const double c[3],
                            const double d[3], const double e[3]);

double pred_insphere(const double a[3], const double b[3], const double c[3], const double d[3],
                     const double e[3])
{
  double s = pred__insphere_semi(a, b, c, d, e);
  return s != 0.0 ? s : insphere_perm(a, b, c, d, e);
}

static double insphere_perm(const double a[3], const double b[3], const double c[3],
                            const double d[3], const double e[3])
{
  double aex = a[0] - e[0], bex = b[0] - e[0], cex = c[0] - e[0], dex = d[0] - e[0];
  double aey = a[1] - e[1], bey = b[1] - e[1], cey = c[1] - e[1], dey = d[1] - e[1];
  double aez = a[2] - e[2], bez = b[2] - e[2], cez = c[2] - e[2], dez = d[2] - e[2];
  double aexbey = aex * bey, bexaey = bex * aey, ab = aexbey - bexaey;
  double bexcey = bex * cey, cexbey = cex * bey, bc = bexcey - cexbey;
  double cexdey = cex * dey, dexcey = dex * cey, cd = cexdey - dexcey;
  double dexaey = dex * aey, aexdey = aex * dey, da = dexaey - aexdey;
  double aexcey = aex * cey, cexaey = cex * aey, ac = aexcey - cexaey;
  double bexdey = bex * dey, dexbey = dex * bey, bd = bexdey - dexbey;
  double abc = aez * bc - bez * ac + cez * ab;
  double bcd = bez * cd - cez * bd + dez * bc;
  double cda = cez * da + dez * ac + aez * cd;
  double dab = dez * ab + aez * bd + bez * da;
  double alift = aex * aex + aey * aey + aez * aez;
  double blift = bex * bex + bey * bey + bez * bez;
  double clift = cex * cex + cey * cey + cez * cez;
  double dlift = dex * dex + dey * dey + dez * dez;
  double det = (dlift * abc - clift * dab) + (blift * cda - alift * bcd);
  double aezp = fabs(aez), bezp = fabs(bez), cezp = fabs(cez), dezp = fabs(dez);
  double abp = fabs(aexbey) + fabs(bexaey), bcp = fabs(bexcey) + fabs(cexbey);
  double cdp = fabs(cexdey) + fabs(dexcey), dap = fabs(dexaey) + fabs(aexdey);
  double acp = fabs(aexcey) + fabs(cexaey), bdp = fabs(bexdey) + fabs(dexbey);
  double perm = (cdp * bezp + bdp * cezp + bcp * dezp) * alift +
                (dap * cezp + acp * dezp + cdp * aezp) * blift +
                (abp * dezp + bdp * aezp + dap * bezp) * clift +
                (bcp * aezp + acp * bezp + abp * cezp) * dlift;
  double bound = isperrboundA * perm;
  /* Shewchuk's layout is positive inside for his orientation, the opposite of ours */
  if (det > bound || -det > bound) return -det;
  return insphere_exact(a, b, c, d, e);
}

int pred_insphere_sos(const double a[3], const double b[3], const double c[3], const double d[3],
                      const double e[3], int ia, int ib, int ic, int id, int ie)
{
  double s = pred__insphere_semi(a, b, c, d, e);
  if (s == 0.0) s = insphere_perm(a, b, c, d, e);
  if (s > 0) return 1;
  if (s < 0) return -1;
  pred_stats.insphere_sos++;
  /* Cospherical: perturb the lifted coordinates, point i by eps^(2^rank(i)), larger identity more
   * (CGAL's side_of_oriented_sphere with perturbation). The coefficient of the largest point's
   * perturbation is the orientation of the other four with e in its place; if that is zero go to
   * the next largest. With five distinct points two steps suffice when abcd is not flat; the loop
   * runs on to the end for the coplanar-hull use in dt3 (abc plus an inner d, e on plane abc). */
  const double *p[5] = {a, b, c, d, e};
  int id5[5] = {ia, ib, ic, id, ie}, ord[5] = {0, 1, 2, 3, 4};
  for (int i = 1; i < 5; i++) /* sort positions by identity, descending */
    for (int j = i; j > 0 && id5[ord[j]] > id5[ord[j - 1]]; j--) {
      int t = ord[j];
      ord[j] = ord[j - 1];
      ord[j - 1] = t;
    }
  for (int k = 0; k < 5; k++) {
    int w = ord[k];
    if (w == 4) return -1; /* e itself largest: outside */
    const double *q[4] = {p[0], p[1], p[2], p[3]};
    q[w] = e;
    double o = pred_orient3d(q[0], q[1], q[2], q[3]);
    if (o > 0) return 1;
    if (o < 0) return -1;
  }
  return -1; /* only for coincident points, which callers exclude */
}
