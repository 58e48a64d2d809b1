/* surfio: surface output by file name (see surfio.h): binary STL and VTK XML PolyData written
 * here, OFF by off.c.
 *
 * DESIGN. Both writers take the surface as it is (no copy): STL writes one 50-byte record per
 * triangle through stdio's buffer, its coordinates and normal as little-endian float32 packed by
 * hand (the format is little-endian whatever the host). The VTP writer compresses each array in
 * VTK's block layout (as vtu.c: UInt64 header [nblocks, block size, last block size, compressed
 * size of each block], blocks of SURFIO_BLOCK bytes made one at a time from the surface's own
 * arrays) into memory first, so the XML header is written once with its real offsets; a surface
 * is small beside its tetrahedral mesh. The frame goes where each format has room for it:
 * Slicer's conventions (STL header text "SPACE=LPS", a FieldData string array SPACE) because
 * Slicer is the one common viewer that reads a frame from mesh files. */
#include "surfio.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <zlib.h>

#include "off.h"
#include "tp_err.h"

enum { SURFIO_BLOCK = 65536 };

/* The file name (after the last '/') ends with suffix and has more before it. */
static int ends_with(const char *p, const char *suffix)
{
  const char *base = strrchr(p, '/');
  base = base ? base + 1 : p;
  size_t n = strlen(base), k = strlen(suffix);
  return n > k && strcasecmp(base + n - k, suffix) == 0;
}

enum surfio_format surfio_format(const char *path)
{
  if (!path) return SURFIO_UNKNOWN;
  if (ends_with(path, ".stl")) return SURFIO_STL;
  if (ends_with(path, ".vtp")) return SURFIO_VTP;
  if (ends_with(path, ".off") || ends_with(path, ".off.gz")) return SURFIO_OFF;
  return SURFIO_UNKNOWN;
}

static int check_indices(const struct surface *s)
{
  if (s->nv < 0 || s->nt < 0 || (s->nv && !s->xyz) || (s->nt && !s->tri)) return -1;
  for (size_t i = 0; i < 3 * (size_t)s->nt; i++)
    if (s->tri[i] < 0 || s->tri[i] >= s->nv) return -1;
  return 0;
}

/* ---- STL ---- */

static void put_f32(uint8_t *p, double v)
{
  float f = (float)v;
  uint32_t u;
  memcpy(&u, &f, 4);
  for (int b = 0; b < 4; b++) p[b] = (uint8_t)(u >> (8 * b));
}

static void put_u32(uint8_t *p, uint32_t u)
{
  for (int b = 0; b < 4; b++) p[b] = (uint8_t)(u >> (8 * b));
}

static int write_stl(FILE *f, const struct surface *s)
{
  _Static_assert(sizeof SURFIO_STL_HEADER <= 81, "the STL header holds 80 bytes");
  uint8_t h[84] = {0}, r[50];
  memcpy(h, SURFIO_STL_HEADER, strlen(SURFIO_STL_HEADER));
  put_u32(h + 80, (uint32_t)s->nt);
  if (fwrite(h, 1, sizeof h, f) != sizeof h) return -1;
  for (int t = 0; t < s->nt; t++) {
    const double *a = s->xyz + 3 * s->tri[3 * t], *b = s->xyz + 3 * s->tri[3 * t + 1],
                 *c = s->xyz + 3 * s->tri[3 * t + 2];
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double n[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
    double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    for (int k = 0; k < 3; k++) {
      put_f32(r + 4 * k, len > 0 ? n[k] / len : 0.0); /* a degenerate triangle: zero normal */
      put_f32(r + 12 + 4 * k, a[k]);
      put_f32(r + 24 + 4 * k, b[k]);
      put_f32(r + 36 + 4 * k, c[k]);
    }
    r[48] = r[49] = 0; /* attribute byte count */
    if (fwrite(r, 1, sizeof r, f) != sizeof r) return -1;
  }
  return 0;
}

/* ---- VTP ---- */

struct buf {
  uint8_t *p; /* owned */
  size_t n, cap;
};

static int buf_room(struct buf *b, size_t k)
{
  if (b->cap - b->n >= k) return 0;
  size_t cap = b->cap ? b->cap : 1 << 16;
  while (cap - b->n < k) cap *= 2;
  uint8_t *p = realloc(b->p, cap);
  if (!p) return -1;
  b->p = p;
  b->cap = cap;
  return 0;
}

enum { V_POINTS, V_CONN, V_OFFS, V_N };

/* Bytes [pos, pos + len) of array a (multiples of 8), made from the surface's own arrays. */
static void fill_block(int a, const struct surface *s, size_t pos, size_t len, uint8_t *dst)
{
  size_t e0 = pos / 8, ne = len / 8;
  for (size_t i = 0; i < ne; i++) {
    int64_t v;
    if (a == V_POINTS) {
      memcpy(dst + 8 * i, s->xyz + e0 + i, 8);
      continue;
    }
    v = a == V_CONN ? s->tri[e0 + i] : (int64_t)(3 * (e0 + i + 1));
    memcpy(dst + 8 * i, &v, 8);
  }
}

/* Array a (n raw bytes) appended to out as VTK's compressed block sequence. */
static int put_array(int a, const struct surface *s, size_t n, struct buf *out, uint8_t *raw, uint8_t *z,
                     size_t zcap)
{
  uint64_t nb = (n + SURFIO_BLOCK - 1) / SURFIO_BLOCK, hdr[3] = {nb, SURFIO_BLOCK, n % SURFIO_BLOCK};
  size_t hpos = out->n, hb = (3 + (size_t)nb) * 8;
  if (buf_room(out, hb)) return TP_ENOMEM;
  memcpy(out->p + hpos, hdr, sizeof hdr);
  out->n += hb;
  for (uint64_t i = 0; i < nb; i++) {
    size_t pos = (size_t)i * SURFIO_BLOCK, len = n - pos < SURFIO_BLOCK ? n - pos : SURFIO_BLOCK;
    fill_block(a, s, pos, len, raw);
    uLongf zl = (uLongf)zcap;
    if (compress2(z, &zl, raw, (uLong)len, 6) != Z_OK) return TP_ENOMEM;
    if (buf_room(out, zl)) return TP_ENOMEM;
    memcpy(out->p + out->n, z, zl);
    out->n += zl;
    uint64_t zs = zl;
    memcpy(out->p + hpos + (3 + (size_t)i) * 8, &zs, 8);
  }
  return 0;
}

/* One string as the value of a VTK XML String array in ascii format: its byte values, then 0. */
static int put_string_array(FILE *f, const char *name, const char *value)
{
  if (fprintf(f, "      <Array type=\"String\" Name=\"%s\" NumberOfTuples=\"1\" format=\"ascii\">\n        ", name) < 0)
    return -1;
  for (const unsigned char *c = (const unsigned char *)value; *c; c++)
    if (fprintf(f, "%u ", *c) < 0) return -1;
  return fputs("0\n      </Array>\n", f) < 0 ? -1 : 0;
}

static int write_vtp(FILE *f, const struct surface *s, int *rc)
{
  uint16_t one = 1;
  uint8_t le;
  memcpy(&le, &one, 1);
  if (le != 1) return *rc = TP_ENOTSUP, -1;
  const size_t n[V_N] = {3 * (size_t)s->nv * 8, 3 * (size_t)s->nt * 8, (size_t)s->nt * 8};
  uint64_t off[V_N];
  struct buf out = {0};
  size_t zcap = compressBound(SURFIO_BLOCK);
  uint8_t *raw = malloc(SURFIO_BLOCK), *z = malloc(zcap);
  int ok = raw && z;
  for (int a = 0; a < V_N && ok; a++) {
    off[a] = out.n;
    ok = put_array(a, s, n[a], &out, raw, z, zcap) == 0;
  }
  free(raw);
  free(z);
  if (!ok) {
    free(out.p);
    return *rc = TP_ENOMEM, -1;
  }
  ok = fprintf(f,
               "<?xml version=\"1.0\"?>\n"
               "<!-- tetrapacs surface. Points are patient coordinates in millimetres in the DICOM LPS "
               "frame (x to the patient's left, y posterior, z superior). -->\n"
               "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" "
               "header_type=\"UInt64\" compressor=\"vtkZLibDataCompressor\">\n"
               "  <PolyData>\n"
               "    <FieldData>\n") >= 0 &&
       put_string_array(f, "SPACE", "LPS") == 0 && put_string_array(f, "UNITS", "mm") == 0 &&
       fprintf(f,
               "    </FieldData>\n"
               "    <Piece NumberOfPoints=\"%d\" NumberOfVerts=\"0\" NumberOfLines=\"0\" "
               "NumberOfStrips=\"0\" NumberOfPolys=\"%d\">\n"
               "      <Points>\n"
               "        <DataArray type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\" "
               "format=\"appended\" offset=\"%llu\"/>\n"
               "      </Points>\n"
               "      <Polys>\n"
               "        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"appended\" offset=\"%llu\"/>\n"
               "        <DataArray type=\"Int64\" Name=\"offsets\" format=\"appended\" offset=\"%llu\"/>\n"
               "      </Polys>\n"
               "    </Piece>\n"
               "  </PolyData>\n"
               "  <AppendedData encoding=\"raw\">\n   _",
               s->nv, s->nt, (unsigned long long)off[V_POINTS], (unsigned long long)off[V_CONN],
               (unsigned long long)off[V_OFFS]) >= 0 &&
       fwrite(out.p, 1, out.n, f) == out.n && fputs("\n  </AppendedData>\n</VTKFile>\n", f) >= 0;
  free(out.p);
  if (!ok) return *rc = TP_EIO, -1;
  return 0;
}

int surfio_write(const char *path, const struct surface *s, char *err, size_t errlen)
{
  enum surfio_format fmt = surfio_format(path);
  if (fmt == SURFIO_UNKNOWN)
    return tp_fail(err, errlen, TP_EINVAL, "%s: unknown surface format: the name must end in %s", path ? path : "(null)",
                   SURFIO_ENDINGS);
  if (!s || check_indices(s)) return tp_fail(err, errlen, TP_EINVAL, "%s: %s", path, "invalid surface");
  if (fmt == SURFIO_OFF) return off_write(path, s, err, errlen);
  FILE *f = fopen(path, "wb");
  if (!f) return tp_fail(err, errlen, TP_EIO, "%s: %s", path, strerror(errno));
  int rc = TP_EIO;
  int bad = fmt == SURFIO_STL ? write_stl(f, s) : write_vtp(f, s, &rc);
  int e = errno;
  if (fclose(f) != 0 && !bad) {
    bad = 1;
    e = errno;
  }
  if (!bad) return 0;
  remove(path);
  if (rc == TP_ENOMEM) return tp_fail(err, errlen, rc, "%s: %s", path, "out of memory");
  if (rc == TP_ENOTSUP) return tp_fail(err, errlen, rc, "%s: %s", path, "big-endian host");
  return tp_fail(err, errlen, TP_EIO, "%s: %s", path, e ? strerror(e) : "write failed");
}
