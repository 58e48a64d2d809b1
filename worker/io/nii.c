/* nii: NIfTI-1 reader and writer. The 348-byte header is built and parsed field by field at
 * fixed offsets (little-endian on write; either byte order on read), so no struct packing or
 * host layout is assumed. */
#include "nii.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#include "tp_err.h"

#define HDR 348

static int ends_gz(const char *p)
{
  size_t n = strlen(p);
  return n > 3 && strcmp(p + n - 3, ".gz") == 0;
}

/* ---- little helpers for fixed-offset fields ---- */
static void put16(uint8_t *h, int off, int16_t v) { memcpy(h + off, &v, 2); }
static void put32(uint8_t *h, int off, int32_t v) { memcpy(h + off, &v, 4); }
static void putf(uint8_t *h, int off, float v) { memcpy(h + off, &v, 4); }

static void swapn(void *p, int size)
{
  uint8_t *b = p;
  for (int i = 0; i < size / 2; i++) {
    uint8_t t = b[i];
    b[i] = b[size - 1 - i];
    b[size - 1 - i] = t;
  }
}
static int16_t get16(const uint8_t *h, int off, int sw)
{
  int16_t v;
  memcpy(&v, h + off, 2);
  if (sw) swapn(&v, 2);
  return v;
}
static int32_t get32(const uint8_t *h, int off, int sw)
{
  int32_t v;
  memcpy(&v, h + off, 4);
  if (sw) swapn(&v, 4);
  return v;
}
static float getf(const uint8_t *h, int off, int sw)
{
  float v;
  memcpy(&v, h + off, 4);
  if (sw) swapn(&v, 4);
  return v;
}

/* Quaternion of the rotation part of a RAS affine, as nifti1_io's nifti_mat44_to_quatern:
 * columns normalised, qfac = sign of the determinant. No polar decomposition: DICOM grids are
 * orthonormal except under gantry tilt, where the qform is only the nearest rigid frame and the
 * sform (exact, sform_code 1) is the one readers use. */
static void mat_to_quat(const double m[4][4], float q[3], float *qfac, float pix[3])
{
  double r[3][3];
  for (int c = 0; c < 3; c++) {
    double l = sqrt(m[0][c] * m[0][c] + m[1][c] * m[1][c] + m[2][c] * m[2][c]);
    pix[c] = (float)l;
    for (int rr = 0; rr < 3; rr++) r[rr][c] = l > 0 ? m[rr][c] / l : (rr == c);
  }
  double det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1]) -
               r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0]) +
               r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
  *qfac = det < 0 ? -1.0f : 1.0f;
  if (det < 0) for (int rr = 0; rr < 3; rr++) r[rr][2] = -r[rr][2];
  double a = r[0][0] + r[1][1] + r[2][2] + 1.0, b, c, d;
  if (a > 0.5) {
    a = 0.5 * sqrt(a);
    b = 0.25 * (r[2][1] - r[1][2]) / a;
    c = 0.25 * (r[0][2] - r[2][0]) / a;
    d = 0.25 * (r[1][0] - r[0][1]) / a;
  } else {
    double xd = 1.0 + r[0][0] - (r[1][1] + r[2][2]), yd = 1.0 + r[1][1] - (r[0][0] + r[2][2]),
           zd = 1.0 + r[2][2] - (r[0][0] + r[1][1]);
    if (xd > 1.0) {
      b = 0.5 * sqrt(xd);
      c = 0.25 * (r[0][1] + r[1][0]) / b;
      d = 0.25 * (r[0][2] + r[2][0]) / b;
      a = 0.25 * (r[2][1] - r[1][2]) / b;
    } else if (yd > 1.0) {
      c = 0.5 * sqrt(yd);
      b = 0.25 * (r[0][1] + r[1][0]) / c;
      d = 0.25 * (r[1][2] + r[2][1]) / c;
      a = 0.25 * (r[0][2] - r[2][0]) / c;
    } else {
      d = 0.5 * sqrt(zd);
      b = 0.25 * (r[0][2] + r[2][0]) / d;
      c = 0.25 * (r[1][2] + r[2][1]) / d;
      a = 0.25 * (r[1][0] - r[0][1]) / d;
    }
    if (a < 0.0) { b = -b; c = -c; d = -d; }
  }
  /* Readers recompute a = sqrt(1 - b^2 - c^2 - d^2) from the float b, c, d; near a half turn
   * (a ~ 0, e.g. an oblique MR plane after the LPS->RAS flip) float rounding alone would give
   * a ~ 1e-3 and tilt the qform by a milliradian. Snap a tiny a to 0 and make (b, c, d) a unit
   * vector, which readers then take as exact. */
  q[0] = (float)b;
  q[1] = (float)c;
  q[2] = (float)d;
  if (a < 1e-4) {
    /* nibabel takes a = 0 only when 1 - |bcd|^2 <= 0 (within 3 float eps); nifti1_io when
     * below 1e-7: nudge the largest component up by ulps until the float sum reaches 1. */
    int big = fabsf(q[0]) >= fabsf(q[1]) && fabsf(q[0]) >= fabsf(q[2]) ? 0 : fabsf(q[1]) >= fabsf(q[2]) ? 1 : 2;
    for (int it = 0; it < 16; it++) {
      double s2 = (double)q[0] * q[0] + (double)q[1] * q[1] + (double)q[2] * q[2];
      if (s2 >= 1.0) break;
      q[big] = nextafterf(q[big], q[big] < 0 ? -2.0f : 2.0f);
    }
  }
}

static void quat_to_mat(float qb, float qc, float qd, float qx, float qy, float qz, float dx,
                        float dy, float dz, float qfac, double m[4][4])
{
  double b = qb, c = qc, d = qd, a = 1.0 - (b * b + c * c + d * d);
  if (a < 1e-7) {
    a = 1.0 / sqrt(b * b + c * c + d * d);
    b *= a; c *= a; d *= a; a = 0.0;
  } else a = sqrt(a);
  double xd = dx > 0 ? dx : 1, yd = dy > 0 ? dy : 1, zd = dz > 0 ? dz : 1;
  if (qfac < 0) zd = -zd;
  vol_mat_identity(m);
  m[0][0] = (a * a + b * b - c * c - d * d) * xd;
  m[0][1] = 2 * (b * c - a * d) * yd;
  m[0][2] = 2 * (b * d + a * c) * zd;
  m[1][0] = 2 * (b * c + a * d) * xd;
  m[1][1] = (a * a + c * c - b * b - d * d) * yd;
  m[1][2] = 2 * (c * d - a * b) * zd;
  m[2][0] = 2 * (b * d - a * c) * xd;
  m[2][1] = 2 * (c * d + a * b) * yd;
  m[2][2] = (a * a + d * d - c * c - b * b) * zd;
  m[0][3] = qx; m[1][3] = qy; m[2][3] = qz;
}

static void lps_ras(double dst[4][4], const double src[4][4])
{
  /* diag(-1,-1,1,1) * src: the same flip both ways. */
  vol_mat_copy(dst, src);
  for (int c = 0; c < 4; c++) { dst[0][c] = -dst[0][c]; dst[1][c] = -dst[1][c]; }
}

static int dtype_size(int dt)
{
  switch (dt) {
  case NII_UINT8: case NII_INT8: return 1;
  case NII_INT16: case NII_UINT16: return 2;
  case NII_INT32: case NII_UINT32: case NII_FLOAT32: return 4;
  case NII_FLOAT64: return 8;
  default: return 0;
  }
}

/* The 352 bytes before the voxels: header and a zero extension flag; descrip NULL: "tetrapacs". */
static void build_header(uint8_t h[HDR + 4], const int dim4[4], const double lps[4][4], int dtype,
                         const char *descrip)
{
  memset(h, 0, HDR + 4);
  int nd = dim4[3] > 1 ? 4 : 3, bpp = dtype_size(dtype);
  double ras[4][4];
  float q[3], qfac, pix[3];
  lps_ras(ras, lps);
  mat_to_quat(ras, q, &qfac, pix);
  put32(h, 0, HDR);
  put16(h, 40, (int16_t)nd);
  for (int a = 0; a < 4; a++) put16(h, 42 + 2 * a, (int16_t)(a < nd ? dim4[a] : 1));
  for (int a = 4; a < 7; a++) put16(h, 42 + 2 * a, 1);
  put16(h, 70, (int16_t)dtype);
  put16(h, 72, (int16_t)(8 * bpp));
  putf(h, 76, qfac);
  for (int a = 0; a < 3; a++) putf(h, 80 + 4 * a, pix[a]);
  putf(h, 92, 1.0f);   /* pixdim[4]: time step unknown here */
  putf(h, 108, (float)(HDR + 4)); /* vox_offset */
  putf(h, 112, 1.0f);  /* scl_slope */
  putf(h, 116, 0.0f);  /* scl_inter */
  h[123] = 10 | 8;     /* xyzt_units: mm, s */
  snprintf((char *)h + 148, 80, "%s", descrip ? descrip : "tetrapacs");
  put16(h, 252, 1);    /* qform_code: scanner */
  put16(h, 254, 1);    /* sform_code: scanner */
  for (int a = 0; a < 3; a++) putf(h, 256 + 4 * a, q[a]);
  for (int a = 0; a < 3; a++) putf(h, 268 + 4 * a, (float)ras[a][3]);
  for (int r = 0; r < 3; r++)
    for (int c = 0; c < 4; c++) putf(h, 280 + 16 * r + 4 * c, (float)ras[r][c]);
  memcpy(h + 344, "n+1\0", 4);
  /* 4 bytes of extension flag stay zero. */
}

struct nii_writer {
  gzFile f;
  char *path;         /* owned: removed again on abort */
  int dtype;
  size_t left;        /* voxels still expected */
  int16_t *buf;       /* int16 conversion chunk */
};

enum { CHUNK = 1 << 16 };

/* A failed gzwrite / gzclose in the user's terms: zlib leaves the system's errno of the failed
 * write(2) (ENOSPC: "No space left on device"), so the caller clears errno before the calls. */
static int write_fail(const char *path, int e, char *err, size_t errlen)
{
  return tp_fail(err, errlen, TP_EIO, "%s: %s", path, e ? strerror(e) : "write failed");
}

int nii_writer_open(const char *path, const int dim4[4], const double lps[4][4], int dtype, struct nii_writer **wp,
                    char *err, size_t errlen)
{
  uint8_t h[HDR + 4];
  *wp = NULL;
  if (dtype != NII_FLOAT32 && dtype != NII_INT16) return tp_fail(err, errlen, TP_EINVAL, "%s: %s", path, "unsupported output datatype");
  struct nii_writer *w = calloc(1, sizeof *w);
  if (!w || !(w->path = strdup(path)) || (dtype == NII_INT16 && !(w->buf = malloc(CHUNK * sizeof(int16_t))))) {
    if (w) { free(w->path); free(w); }
    return tp_fail(err, errlen, TP_ENOMEM, "%s: %s", path, "out of memory");
  }
  w->dtype = dtype;
  w->left = vol_nvox3(dim4) * (size_t)(dim4[3] < 1 ? 1 : dim4[3]);
  build_header(h, dim4, lps, dtype, NULL);
  w->f = gzopen(path, ends_gz(path) ? "wb6" : "wbT");
  if (!w->f) {
    int rc = tp_fail(err, errlen, TP_EIO, "%s: %s", path, strerror(errno));
    free(w->buf); free(w->path); free(w);
    return rc;
  }
  errno = 0;
  if (gzwrite(w->f, h, sizeof h) != (int)sizeof h) {
    int e = errno;
    nii_writer_abort(w);
    return write_fail(path, e, err, errlen);
  }
  *wp = w;
  return 0;
}

static int fits16(const float *d, size_t m);
static void to_int16(const float *src, int16_t *dst, size_t m);
static int exact_int16(const float *src, int16_t *dst, size_t m);

/* check: refuse values that int16 would not hold exactly (the streaming caller's speculation) */
static int writer_put(struct nii_writer *w, const float *v, size_t n, int check, char *err, size_t errlen)
{
  if (n > w->left) return tp_fail(err, errlen, TP_EINVAL, "%s: %s", w->path, "more voxels than the header says");
  int ok = 1;
  errno = 0;
  if (w->dtype == NII_INT16) {
    for (size_t off = 0; ok && off < n; off += CHUNK) {
      size_t m = n - off < CHUNK ? n - off : CHUNK;
      if (!check) to_int16(v + off, w->buf, m);
      else if (!exact_int16(v + off, w->buf, m)) return tp_fail(err, errlen, TP_ERANGE, "%s: %s", w->path, "values do not fit int16");
      ok = gzwrite(w->f, w->buf, (unsigned)(m * 2)) == (int)(m * 2);
    }
  } else {
    const uint8_t *p = (const uint8_t *)v;
    size_t nbytes = n * 4;
    for (size_t off = 0; ok && off < nbytes;) {
      unsigned chunk = nbytes - off > (1u << 30) ? (1u << 30) : (unsigned)(nbytes - off);
      ok = gzwrite(w->f, p + off, chunk) == (int)chunk;
      off += chunk;
    }
  }
  if (!ok) return write_fail(w->path, errno, err, errlen);
  w->left -= n;
  return 0;
}

int nii_writer_put(struct nii_writer *w, const float *v, size_t n, char *err, size_t errlen)
{
  return writer_put(w, v, n, 1, err, errlen);
}

int nii_writer_close(struct nii_writer *w, char *err, size_t errlen)
{
  int rc = 0;
  if (w->left) rc = tp_fail(err, errlen, TP_EINVAL, "%s: %s", w->path, "fewer voxels than the header says");
  errno = 0;
  int zc = gzclose(w->f);
  w->f = NULL;
  if (!rc && zc != Z_OK) rc = write_fail(w->path, errno, err, errlen);
  if (rc) remove(w->path);
  free(w->buf);
  free(w->path);
  free(w);
  return rc;
}

void nii_writer_abort(struct nii_writer *w)
{
  if (!w) return;
  if (w->f) gzclose(w->f);
  remove(w->path);
  free(w->buf);
  free(w->path);
  free(w);
}

/* A whole volume (float32 or int16: floats converted on the way out in small chunks, no second
 * copy of the volume in memory) through the same writer the streaming path uses. */
static int write_floats(const char *path, const int dim4[4], const double lps[4][4], int dtype, const float *data,
                        char *err, size_t errlen)
{
  struct nii_writer *w;
  int rc = nii_writer_open(path, dim4, lps, dtype, &w, err, errlen);
  if (rc) return rc;
  if ((rc = writer_put(w, data, w->left, 0, err, errlen))) { nii_writer_abort(w); return rc; }
  return nii_writer_close(w, err, errlen);
}

static int write_bytes(const char *path, const int dim4[4], const double lps[4][4], int dtype, const void *data,
                       size_t nbytes, const char *descrip, char *err, size_t errlen)
{
  uint8_t h[HDR + 4];
  build_header(h, dim4, lps, dtype, descrip);
  gzFile f = gzopen(path, ends_gz(path) ? "wb6" : "wbT");
  if (!f) return tp_fail(err, errlen, TP_EIO, "%s: %s", path, strerror(errno));
  errno = 0;
  int ok = gzwrite(f, h, sizeof h) == (int)sizeof h;
  const uint8_t *p = data;
  for (size_t off = 0; ok && off < nbytes;) {
    unsigned chunk = nbytes - off > (1u << 30) ? (1u << 30) : (unsigned)(nbytes - off);
    ok = gzwrite(f, p + off, chunk) == (int)chunk;
    off += chunk;
  }
  int e = errno;
  if (gzclose(f) != Z_OK && ok) {
    ok = 0;
    e = errno;
  }
  if (!ok) {
    remove(path);
    return write_fail(path, e, err, errlen);
  }
  return 0;
}

/* Hot loops over every voxel: written branch-free in blocks so that the compiler vectorises them. */
#if defined(__GNUC__) && !defined(__clang__)
#define HOT __attribute__((optimize("O3", "no-trapping-math"))) /* lets GCC if-convert and vectorise */
#else
#define HOT
#endif
HOT static int fits16(const float *d, size_t n)
{
  for (size_t off = 0; off < n; off += 4096) {
    size_t m = n - off < 4096 ? n - off : 4096;
    int bad = 0;
    for (size_t i = 0; i < m; i++) {
      float x = d[off + i];
      /* out of range or NaN -> 0 first, so that the truncating cast is defined (and then x != 0
       * is caught by the comparison); in range, x is an integer iff the round trip is exact */
      float c = x >= -32768.0f && x <= 32767.0f ? x : 0.0f;
      bad |= (float)(int32_t)c != x;
    }
    if (bad) return 0;
  }
  return 1;
}

int nii_fits_int16(const struct volume *v)
{
  return fits16(v->data, vol_nvox3(v->dim) * (size_t)v->dim[3]);
}

/* fits16, then the conversion, which is exact once fits16 holds: 0 (dst untouched) when a value
 * is not an integer in int16's range */
HOT static int exact_int16(const float *src, int16_t *dst, size_t n)
{
  if (!fits16(src, n)) return 0;
  for (size_t i = 0; i < n; i++) dst[i] = (int16_t)(int32_t)src[i];
  return 1;
}

/* clamp, then round half away from zero (NaN -> 0) */
HOT static void to_int16(const float *src, int16_t *dst, size_t m)
{
  for (size_t i = 0; i < m; i++) {
    float x = src[i];
    x = x == x ? x : 0.0f;
    x = x < -32768.0f ? -32768.0f : x;
    x = x > 32767.0f ? 32767.0f : x;
    dst[i] = (int16_t)(int32_t)(x + copysignf(0.5f, x));
  }
}

int nii_write_volume(const char *path, const struct volume *v, int dtype, char *err, size_t errlen)
{
  if (dtype != NII_FLOAT32 && dtype != NII_INT16) return tp_fail(err, errlen, TP_EINVAL, "%s: %s", path, "unsupported output datatype");
  return write_floats(path, v->dim, v->ijk_to_lps, dtype, v->data, err, errlen);
}

int nii_write_mask(const char *path, const struct mask *m, const char *descrip, char *err, size_t errlen)
{
  int d4[4] = {m->dim[0], m->dim[1], m->dim[2], 1};
  return write_bytes(path, d4, m->ijk_to_lps, NII_UINT8, m->data, vol_nvox3(m->dim), descrip, err, errlen);
}

static int gzread_all(gzFile f, void *buf, size_t n)
{
  uint8_t *p = buf;
  while (n) {
    unsigned chunk = n > (1u << 30) ? (1u << 30) : (unsigned)n;
    int r = gzread(f, p, chunk);
    if (r <= 0) return -1;
    p += r;
    n -= (size_t)r;
  }
  return 0;
}

/* Opens path and reads its header into h: *fp open at the end of the header, *sw whether the
 * file's byte order is the other one. On an error nothing is left open. */
static int open_header(const char *path, gzFile *fp, uint8_t h[HDR], int *sw, char *err, size_t errlen)
{
  int rc;
  gzFile f = gzopen(path, "rb");
  if (!f) return tp_fail(err, errlen, errno == ENOENT ? TP_ENOENT : TP_EIO, "%s: %s", path, strerror(errno));
  if (gzread_all(f, h, HDR)) { rc = tp_fail(err, errlen, TP_ENIFTI, "%s: %s", path, "short header"); goto fail; }
  *sw = 0;
  if (get32(h, 0, 0) != HDR) {
    if (get32(h, 0, 1) != HDR) { rc = tp_fail(err, errlen, TP_ENIFTI, "%s: %s", path, "not a NIfTI-1 file"); goto fail; }
    *sw = 1;
  }
  if (memcmp(h + 344, "n+1", 3) != 0) { rc = tp_fail(err, errlen, TP_ENIFTI, "%s: %s", path, "not a single-file NIfTI-1 (magic)"); goto fail; }
  *fp = f;
  return 0;
fail:
  gzclose(f);
  return rc;
}

int nii_read_descrip(const char *path, char out[80], char *err, size_t errlen)
{
  uint8_t h[HDR];
  gzFile f;
  int sw;
  out[0] = 0;
  int rc = open_header(path, &f, h, &sw, err, errlen);
  if (rc) return rc;
  gzclose(f);
  memcpy(out, h + 148, 79);
  out[79] = 0;
  return 0;
}

int nii_read_volume(const char *path, struct volume *out, char *err, size_t errlen)
{
  uint8_t h[HDR];
  void *raw = NULL;
  int rc;
  memset(out, 0, sizeof *out);
  gzFile f;
  int sw;
  if ((rc = open_header(path, &f, h, &sw, err, errlen))) return rc;
  int nd = get16(h, 40, sw), dim[4] = {1, 1, 1, 1};
  if (nd < 1 || nd > 7) { rc = tp_fail(err, errlen, TP_ENIFTI, "%s: %s", path, "bad dim[0]"); goto fail; }
  for (int a = 0; a < nd; a++) {
    int d = get16(h, 42 + 2 * a, sw);
    if (d < 1) { rc = tp_fail(err, errlen, TP_ENIFTI, "%s: %s", path, "non-positive dimension"); goto fail; }
    if (a < 4) dim[a] = d;
    else if (d != 1) { rc = tp_fail(err, errlen, TP_ENIFTI, "%s: %s", path, "more than 4 dimensions"); goto fail; }
  }
  int dt = get16(h, 70, sw), bpp = dtype_size(dt);
  if (!bpp) { rc = tp_fail(err, errlen, TP_ENIFTI, "%s: %s", path, "unsupported datatype"); goto fail; }
  float vox_off = getf(h, 108, sw), slope = getf(h, 112, sw), inter = getf(h, 116, sw);
  if (!(vox_off >= HDR) || vox_off > (1 << 24)) { rc = tp_fail(err, errlen, TP_ENIFTI, "%s: %s", path, "bad vox_offset"); goto fail; }
  if (!isfinite(slope) || slope == 0.0f) { slope = 1.0f; inter = 0.0f; }
  if (!isfinite(inter)) inter = 0.0f;
  double ras[4][4];
  int qcode = get16(h, 252, sw), scode = get16(h, 254, sw);
  if (scode > 0) {
    vol_mat_identity(ras);
    for (int r = 0; r < 3; r++)
      for (int c = 0; c < 4; c++) ras[r][c] = getf(h, 280 + 16 * r + 4 * c, sw);
  } else if (qcode > 0) {
    quat_to_mat(getf(h, 256, sw), getf(h, 260, sw), getf(h, 264, sw), getf(h, 268, sw),
                getf(h, 272, sw), getf(h, 276, sw), getf(h, 80, sw), getf(h, 84, sw),
                getf(h, 88, sw), getf(h, 76, sw), ras);
  } else {
    vol_mat_identity(ras);
    for (int a = 0; a < 3; a++) { float p = getf(h, 80 + 4 * a, sw); ras[a][a] = p > 0 ? p : 1; }
  }
  if (gzseek(f, (z_off_t)vox_off, SEEK_SET) < 0) { rc = tp_fail(err, errlen, TP_ENIFTI, "%s: %s", path, "cannot reach data"); goto fail; }
  rc = vol_alloc(out, dim);
  if (rc) { tp_fail(err, errlen, rc, "%s: %s", path, "dimensions too large"); goto fail; }
  lps_ras(out->ijk_to_lps, ras);
  size_t n = vol_nvox3(dim) * (size_t)dim[3];
  raw = malloc(n * (size_t)bpp);
  if (!raw) { rc = tp_fail(err, errlen, TP_ENOMEM, "%s: %s", path, "out of memory"); goto fail; }
  if (gzread_all(f, raw, n * (size_t)bpp)) { rc = tp_fail(err, errlen, TP_ENIFTI, "%s: %s", path, "data shorter than its header says"); goto fail; }
  for (size_t i = 0; i < n; i++) {
    uint8_t *p = (uint8_t *)raw + i * (size_t)bpp;
    if (sw) swapn(p, bpp);
    double x;
    switch (dt) {
    case NII_UINT8: x = *p; break;
    case NII_INT8: x = (int8_t)*p; break;
    case NII_INT16: { int16_t t; memcpy(&t, p, 2); x = t; break; }
    case NII_UINT16: { uint16_t t; memcpy(&t, p, 2); x = t; break; }
    case NII_INT32: { int32_t t; memcpy(&t, p, 4); x = t; break; }
    case NII_UINT32: { uint32_t t; memcpy(&t, p, 4); x = t; break; }
    case NII_FLOAT32: { float t; memcpy(&t, p, 4); x = t; break; }
    default: { double t; memcpy(&t, p, 8); x = t; break; }
    }
    out->data[i] = (float)(x * slope + inter);
  }
  free(raw);
  gzclose(f);
  return 0;
fail:
  free(raw);
  vol_free(out);
  gzclose(f);
  return rc;
}

int nii_read_mask(const char *path, struct mask *out, char *err, size_t errlen)
{
  struct volume v;
  memset(out, 0, sizeof *out);
  int rc = nii_read_volume(path, &v, err, errlen);
  if (rc) return rc;
  if (v.dim[3] != 1) { rc = tp_fail(err, errlen, TP_ENIFTI, "%s: %s", path, "label image is 4-D"); goto fail; }
  rc = mask_alloc(out, v.dim);
  if (rc) goto fail;
  vol_mat_copy(out->ijk_to_lps, v.ijk_to_lps);
  size_t n = vol_nvox3(v.dim);
  for (size_t i = 0; i < n; i++) {
    float x = v.data[i];
    if (!(x >= 0.0f && x <= 255.0f) || x != rintf(x)) {
      rc = tp_fail(err, errlen, TP_ENIFTI, "%s: %s", path, "label values must be integers 0..255");
      mask_free(out);
      goto fail;
    }
    out->data[i] = (uint8_t)x;
  }
  vol_free(&v);
  return 0;
fail:
  vol_free(&v);
  return rc;
}
