/* vtu: VTK XML UnstructuredGrid writer and reader (see vtu.h for the layout).
 *
 * DESIGN. The writer streams: it writes the XML header with every offset padded to a fixed
 * width, then each array's block header and its zlib blocks, one 64 KiB block of raw bytes made
 * from the mesh's own arrays at a time (connectivity converted to Int64 per block, never as a
 * whole copy), goes back to fill in each array's block sizes, and at the end rewrites the header
 * with the real offsets (the same length). So writing costs two 64 KiB buffers, not a copy of the
 * mesh plus its compressed image. The reader loads the whole file, blanks XML comments, finds each
 * <DataArray> by its enclosing section (Points, Cells, CellData, PointData), checks type, component
 * count and format against what a tetrahedral mesh must hold, and inflates the block sequence,
 * checking that every block header and size stays inside the file and adds up to the size the
 * counts imply. Only little-endian hosts are supported (the file says LittleEndian; checked at run
 * time). */
#include "vtu.h"

#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#include "tp_err.h"

static int little_endian(void)
{
  uint16_t one = 1;
  uint8_t b;
  memcpy(&b, &one, 1);
  return b == 1;
}

/* ---- writer ---- */

/* The arrays in file order (the appended section), and how block bytes of each are made. */
enum { A_POINTS, A_CONN, A_OFFS, A_TYPES, A_REGION, A_DIH, A_BND, A_N };
static const size_t elem_size[A_N] = {8, 8, 8, 1, 4, 8, 1};

/* Fills dst with bytes [pos, pos + len) of array a (pos and len multiples of its element size),
 * converting from the mesh's own arrays: no whole-array copy is ever made. */
static void fill_block(int a, const struct tetmesh *m, const double *mind, size_t pos, size_t len,
                       uint8_t *dst)
{
  size_t e0 = pos / elem_size[a], ne = len / elem_size[a];
  switch (a) {
  case A_POINTS:
    memcpy(dst, (const uint8_t *)m->xyz + pos, len);
    break;
  case A_CONN:
    for (size_t i = 0; i < ne; i++) {
      int64_t v = m->tet[e0 + i];
      memcpy(dst + 8 * i, &v, 8);
    }
    break;
  case A_OFFS:
    for (size_t i = 0; i < ne; i++) {
      int64_t v = (int64_t)(4 * (e0 + i + 1));
      memcpy(dst + 8 * i, &v, 8);
    }
    break;
  case A_TYPES:
    memset(dst, 10, len); /* VTK_TETRA */
    break;
  case A_REGION:
    for (size_t i = 0; i < ne; i++) {
      int32_t v = m->region ? m->region[e0 + i] : 1;
      memcpy(dst + 4 * i, &v, 4);
    }
    break;
  case A_DIH:
    if (mind)
      memcpy(dst, (const uint8_t *)mind + pos, len);
    else
      memset(dst, 0, len);
    break;
  default: /* A_BND */
    if (m->boundary)
      memcpy(dst, m->boundary + pos, len);
    else
      memset(dst, 0, len);
    break;
  }
}

/* The XML header. Every offset is followed by spaces up to a fixed width (whitespace before "/>"
 * is plain XML), so the header has the same length before and after the offsets are known. */
static int put_header(FILE *f, size_t nv, size_t nt, const uint64_t off[A_N])
{
  char o[A_N][32];
  for (int a = 0; a < A_N; a++)
    snprintf(o[a], sizeof o[a], "\"%-20llu", (unsigned long long)off[a]);
  for (int a = 0; a < A_N; a++) { /* the closing quote goes right after the digits */
    char *sp = strchr(o[a], ' ');
    if (sp) {
      size_t nd = (size_t)(sp - o[a]);
      memmove(o[a] + nd + 1, o[a] + nd, strlen(o[a] + nd) + 1);
      o[a][nd] = '"';
    } else
      strcat(o[a], "\"");
  }
  return fprintf(
      f,
      "<?xml version=\"1.0\"?>\n"
      "<!-- tetrapacs tetrahedral mesh. Points are patient coordinates in millimetres in "
      "the DICOM LPS frame (x to the patient's left, y posterior, z superior). -->\n"
      "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" "
      "header_type=\"UInt64\" compressor=\"vtkZLibDataCompressor\">\n"
      "  <UnstructuredGrid>\n"
      "    <Piece NumberOfPoints=\"%zu\" NumberOfCells=\"%zu\">\n"
      "      <PointData Scalars=\"boundary\">\n"
      "        <DataArray type=\"UInt8\" Name=\"boundary\" format=\"appended\" "
      "offset=%s/>\n"
      "      </PointData>\n"
      "      <CellData Scalars=\"region\">\n"
      "        <DataArray type=\"Int32\" Name=\"region\" format=\"appended\" offset=%s/>\n"
      "        <DataArray type=\"Float64\" Name=\"min_dihedral\" format=\"appended\" "
      "offset=%s/>\n"
      "      </CellData>\n"
      "      <Points>\n"
      "        <DataArray type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\" "
      "format=\"appended\" offset=%s/>\n"
      "      </Points>\n"
      "      <Cells>\n"
      "        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"appended\" "
      "offset=%s/>\n"
      "        <DataArray type=\"Int64\" Name=\"offsets\" format=\"appended\" offset=%s/>\n"
      "        <DataArray type=\"UInt8\" Name=\"types\" format=\"appended\" offset=%s/>\n"
      "      </Cells>\n"
      "    </Piece>\n"
      "  </UnstructuredGrid>\n"
      "  <AppendedData encoding=\"raw\">\n   _",
      nv, nt, o[A_BND], o[A_REGION], o[A_DIH], o[A_POINTS], o[A_CONN], o[A_OFFS], o[A_TYPES]);
}

/* Writes array a as VTK's compressed block sequence at the file's current end: a block header
 * with zero sizes, the blocks one by one (one block of raw bytes in memory at a time), then the
 * header again with the sizes. *len gets the bytes written. zlib's fastest level: on the heart
 * (255k tets) level 6 took 0.65 s of a 2.5 s tetra run for checks and writing, level 1 0.28 s,
 * for a file 3 % larger (5.30 vs 5.14 MB); the mesh arrays are mostly incompressible doubles. */
static int put_array(FILE *f, int a, const struct tetmesh *m, const double *mind, size_t n,
                     uint8_t *raw, uint8_t *z, size_t zcap, uint64_t *len)
{
  uint64_t nb = (n + VTU_BLOCK - 1) / VTU_BLOCK;
  uint64_t *hdr = calloc(3 + nb, sizeof *hdr);
  if (!hdr) return TP_ENOMEM;
  hdr[0] = nb;
  hdr[1] = VTU_BLOCK;
  hdr[2] = n % VTU_BLOCK;
  int rc = TP_EIO;
  long start = ftell(f);
  size_t hb = (3 + (size_t)nb) * sizeof *hdr;
  if (start < 0 || fwrite(hdr, 1, hb, f) != hb) goto out;
  uint64_t total = hb;
  for (uint64_t i = 0; i < nb; i++) {
    size_t pos = (size_t)i * VTU_BLOCK, blen = n - pos < VTU_BLOCK ? n - pos : VTU_BLOCK;
    fill_block(a, m, mind, pos, blen, raw);
    uLongf zl = zcap;
    if (compress2(z, &zl, raw, blen, Z_BEST_SPEED) != Z_OK) {
      rc = TP_ENOMEM;
      goto out;
    }
    if (fwrite(z, 1, zl, f) != zl) goto out;
    hdr[3 + i] = zl;
    total += zl;
  }
  if (fseek(f, start, SEEK_SET) || fwrite(hdr, 1, hb, f) != hb || fseek(f, 0, SEEK_END)) goto out;
  *len = total;
  rc = 0;
out:
  free(hdr);
  return rc;
}

int vtu_write(const char *path, const struct tetmesh *m, const double *min_dihedral, char *err,
              size_t errlen)
{
  uint64_t off[A_N] = {0};
  uint8_t *raw = NULL, *z = NULL;
  char *tmp = NULL;
  FILE *f = NULL;
  int rc = 0;

  if (!little_endian()) return tp_fail(err, errlen, TP_ENOTSUP, "%s: %s", path, "big-endian host");
  if (!m || m->nv < 0 || m->nt < 0 || (m->nv && !m->xyz) || (m->nt && !m->tet))
    return tp_fail(err, errlen, TP_EINVAL, "%s: %s", path, "invalid mesh");
  size_t nt = (size_t)m->nt, nv = (size_t)m->nv;
  for (size_t i = 0; i < 4 * nt; i++)
    if (m->tet[i] < 0 || m->tet[i] >= m->nv)
      return tp_fail(err, errlen, TP_EINVAL, "%s: %s", path, "tetrahedron vertex index out of range");
  const size_t n[A_N] = {3 * nv * 8, 4 * nt * 8, nt * 8, nt, nt * 4, nt * 8, nv};
  size_t zcap = compressBound(VTU_BLOCK);
  raw = malloc(VTU_BLOCK);
  z = malloc(zcap);
  size_t pl = strlen(path);
  tmp = malloc(pl + 5);
  if (!raw || !z || !tmp) {
    rc = TP_ENOMEM;
    goto fail;
  }
  memcpy(tmp, path, pl);
  memcpy(tmp + pl, ".tmp", 5);
  f = fopen(tmp, "wb");
  if (!f) {
    rc = tp_fail(err, errlen, TP_EIO, "%s: %s", tmp, strerror(errno));
    goto fail;
  }
  int hl = put_header(f, nv, nt, off);
  uint64_t at = 0;
  for (int a = 0; a < A_N && hl > 0; a++) {
    uint64_t len = 0;
    off[a] = at;
    if ((rc = put_array(f, a, m, min_dihedral, n[a], raw, z, zcap, &len))) goto fail_io;
    at += len;
  }
  /* the header again, now with the offsets: same length, so the data stays where it is */
  if (hl <= 0 || fputs("\n  </AppendedData>\n</VTKFile>\n", f) < 0 || fseek(f, 0, SEEK_SET) ||
      put_header(f, nv, nt, off) != hl || fflush(f) != 0) {
    rc = TP_EIO;
    goto fail_io;
  }
  if (fclose(f) != 0) {
    f = NULL;
    rc = tp_fail(err, errlen, TP_EIO, "%s: %s", tmp, strerror(errno));
    goto fail;
  }
  f = NULL;
  if (rename(tmp, path) != 0) {
    rc = tp_fail(err, errlen, TP_EIO, "%s: %s", path, strerror(errno));
    goto fail;
  }
  free(tmp);
  tmp = NULL;
  goto fail;
fail_io:
  if (rc == TP_EIO) tp_fail(err, errlen, rc, "%s: %s", tmp, strerror(errno ? errno : EIO));
fail:
  if (f) fclose(f);
  if (tmp) {
    remove(tmp);
    free(tmp);
  }
  if (rc == TP_ENOMEM) tp_fail(err, errlen, rc, "%s: %s", path, "out of memory");
  free(raw);
  free(z);
  return rc;
}

/* ---- reader ---- */

struct file {
  char *p;        /* owned: the whole file, NUL-terminated */
  size_t n;       /* bytes */
  size_t xml_end; /* the '_' that starts the appended data */
  int hsize;      /* header integer size: 4 or 8 */
  int compressed; /* zlib blocks */
};

static const char *find_in(const char *p, const char *end, const char *s)
{
  size_t k = strlen(s);
  for (; p + k <= end; p++)
    if (!memcmp(p, s, k)) return p;
  return NULL;
}

/* Copies the value of attribute name in the tag [t, tend) into v; 0 if found. */
static int get_attr(const char *t, const char *tend, const char *name, char *v, size_t vn)
{
  size_t k = strlen(name);
  for (const char *p = t; p + k + 2 < tend; p++) {
    if (memcmp(p, name, k) || p[k] != '=' || (p[k + 1] != '"' && p[k + 1] != '\'')) continue;
    if (p > t && p[-1] != ' ' && p[-1] != '\t' && p[-1] != '\n' && p[-1] != '\r') continue;
    char q = p[k + 1];
    const char *s = p + k + 2, *e = s;
    while (e < tend && *e != q)
      e++;
    if (e >= tend || (size_t)(e - s) >= vn) return -1;
    memcpy(v, s, (size_t)(e - s));
    v[e - s] = 0;
    return 0;
  }
  return -1;
}

static int parse_size(const char *s, uint64_t max, uint64_t *out)
{
  char *e;
  if (!*s || *s == '-') return -1;
  errno = 0;
  unsigned long long v = strtoull(s, &e, 10);
  if (errno || *e || v > max) return -1;
  *out = v;
  return 0;
}

static uint64_t get_uint(const struct file *f, size_t pos)
{
  if (f->hsize == 8) {
    uint64_t v;
    memcpy(&v, f->p + pos, 8);
    return v;
  }
  uint32_t v;
  memcpy(&v, f->p + pos, 4);
  return v;
}

/* Inflates the array at appended offset into dst (exactly want bytes). */
static int read_array(const struct file *f, uint64_t offset, void *dst, size_t want,
                      const char **why)
{
  size_t base = f->xml_end + 1, hs = (size_t)f->hsize;
  if (offset > f->n - base) return *why = "array offset past the end of the file", -1;
  size_t pos = base + (size_t)offset;
  if (!f->compressed) {
    if (f->n - pos < hs) return *why = "truncated array header", -1;
    uint64_t sz = get_uint(f, pos);
    if (sz != want) return *why = "array size does not match the counts", -1;
    if (f->n - pos - hs < want) return *why = "truncated array", -1;
    memcpy(dst, f->p + pos + hs, want);
    return 0;
  }
  if (f->n - pos < 3 * hs) return *why = "truncated block header", -1;
  uint64_t nb = get_uint(f, pos), bs = get_uint(f, pos + hs), last = get_uint(f, pos + 2 * hs);
  if (bs == 0 || bs > (1u << 30) || last > bs || nb > (f->n - pos) / hs)
    return *why = "invalid block header", -1;
  uint64_t total = nb == 0 ? 0 : (nb - 1) * bs + (last ? last : bs);
  if (total != want) return *why = "array size does not match the counts", -1;
  size_t zpos = pos + (3 + (size_t)nb) * hs, done = 0;
  if (zpos > f->n) return *why = "truncated block header", -1;
  for (uint64_t i = 0; i < nb; i++) {
    uint64_t zs = get_uint(f, pos + (3 + (size_t)i) * hs);
    size_t len = (i + 1 < nb || !last) ? (size_t)bs : (size_t)last;
    if (zs > f->n - zpos) return *why = "compressed block past the end of the file", -1;
    uLongf out = len;
    if (uncompress((Bytef *)dst + done, &out, (const Bytef *)f->p + zpos, (uLong)zs) != Z_OK ||
        out != len)
      return *why = "corrupt compressed block", -1;
    done += len;
    zpos += (size_t)zs;
  }
  return 0;
}

struct arr {
  const char *section; /* "Points", "Cells", "CellData", "PointData" */
  const char *name;    /* Name attribute (NULL: any, for Points) */
  const char *type;    /* required type */
  int ncomp;           /* required NumberOfComponents */
  int found;
  uint64_t offset;
};

/* The whole file into f->p (NUL-terminated, f->n bytes). */
static int slurp(const char *path, struct file *f, char *err, size_t errlen)
{
  int rc = 0;
  FILE *fp = fopen(path, "rb");
  if (!fp) return tp_fail(err, errlen, errno == ENOENT ? TP_ENOENT : TP_EIO, "%s: %s", path, strerror(errno));
  if (fseek(fp, 0, SEEK_END) != 0) {
    rc = tp_fail(err, errlen, TP_EIO, "%s: %s", path, "cannot seek");
    goto out;
  }
  long len = ftell(fp);
  if (len < 0 || (unsigned long)len > ((size_t)1 << 34)) {
    rc = tp_fail(err, errlen, TP_EVTU, "%s: %s", path, "file size invalid or over 16 GiB");
    goto out;
  }
  rewind(fp);
  f->n = (size_t)len;
  f->p = malloc(f->n + 1);
  if (!f->p) {
    rc = tp_fail(err, errlen, TP_ENOMEM, "%s: %s", path, "out of memory");
    goto out;
  }
  if (fread(f->p, 1, f->n, fp) != f->n) {
    rc = tp_fail(err, errlen, TP_EIO, "%s: %s", path, "short read");
    goto out;
  }
  f->p[f->n] = 0;
out:
  fclose(fp);
  return rc;
}

/* The XML part: where it ends (the '_' after <AppendedData ...>: f->xml_end), its comments
 * blanked so that their text is never taken for markup, and the <VTKFile> attributes (type,
 * byte order, header size, compressor). Returns the end of the <VTKFile> tag, or NULL with *why. */
static const char *read_vtkfile(struct file *f, const char **why)
{
  const char *end = f->p + f->n;
  const char *ad = find_in(f->p, end, "<AppendedData");
  const char *vt = find_in(f->p, ad ? ad : end, "<VTKFile");
  if (!ad || !vt) return *why = "no <VTKFile> or <AppendedData> element", NULL;
  const char *adend = memchr(ad, '>', (size_t)(end - ad));
  if (!adend) return *why = "unterminated <AppendedData>", NULL;
  char v[64];
  if (get_attr(ad, adend, "encoding", v, sizeof v) || strcmp(v, "raw")) return *why = "AppendedData encoding is not raw", NULL;
  const char *us = adend + 1;
  while (us < end && (*us == ' ' || *us == '\n' || *us == '\r' || *us == '\t'))
    us++;
  if (us >= end || *us != '_') return *why = "AppendedData does not start with '_'", NULL;
  f->xml_end = (size_t)(us - f->p);
  for (char *c = f->p; (c = (char *)find_in(c, f->p + f->xml_end, "<!--")) != NULL;) {
    char *ce = (char *)find_in(c, f->p + f->xml_end, "-->");
    if (!ce) return *why = "unterminated comment", NULL;
    memset(c, ' ', (size_t)(ce + 3 - c));
  }
  const char *xend = f->p + f->xml_end;
  const char *vtend = memchr(vt, '>', (size_t)(xend - vt));
  if (!vtend) return *why = "unterminated <VTKFile>", NULL;
  if (get_attr(vt, vtend, "type", v, sizeof v) || strcmp(v, "UnstructuredGrid")) return *why = "not an UnstructuredGrid file", NULL;
  if (!get_attr(vt, vtend, "byte_order", v, sizeof v) && strcmp(v, "LittleEndian")) return *why = "byte order is not LittleEndian", NULL;
  f->hsize = 4;
  if (!get_attr(vt, vtend, "header_type", v, sizeof v)) {
    if (!strcmp(v, "UInt64"))
      f->hsize = 8;
    else if (strcmp(v, "UInt32"))
      return *why = "header_type is neither UInt32 nor UInt64", NULL;
  }
  if (!get_attr(vt, vtend, "compressor", v, sizeof v)) {
    if (strcmp(v, "vtkZLibDataCompressor")) return *why = "unsupported compressor (only vtkZLibDataCompressor)", NULL;
    f->compressed = 1;
  }
  return vtend;
}

/* The one <Piece> after the <VTKFile> tag and its point and cell counts. Returns the end of the
 * <Piece> tag, or NULL with *why. */
static const char *read_piece(const char *vtend, const char *xend, uint64_t *nv, uint64_t *nt, const char **why)
{
  const char *pc = find_in(vtend, xend, "<Piece");
  const char *pcend = pc ? memchr(pc, '>', (size_t)(xend - pc)) : NULL;
  char v[64];
  if (!pcend || find_in(pcend, xend, "<Piece")) return *why = "expected exactly one <Piece>", NULL;
  if (get_attr(pc, pcend, "NumberOfPoints", v, sizeof v) || parse_size(v, INT32_MAX / 4, nv) ||
      get_attr(pc, pcend, "NumberOfCells", v, sizeof v) || parse_size(v, INT32_MAX / 4, nt))
    return *why = "missing or invalid NumberOfPoints / NumberOfCells", NULL;
  return pcend;
}

/* Each <DataArray> of the piece matched against want[] by its enclosing section and Name: its
 * type, component count and appended offset checked. The first nreq are required. 0, or -1
 * with *why. */
static int find_arrays(const char *pcend, const char *xend, struct arr *want, size_t nwant, size_t nreq, const char **why)
{
  static const char *sections[] = {"Points", "Cells", "CellData", "PointData", "FieldData"};
  for (const char *t = pcend; (t = find_in(t, xend, "<DataArray")) != NULL; t++) {
    const char *te = memchr(t, '>', (size_t)(xend - t));
    if (!te) return *why = "unterminated <DataArray>", -1;
    /* enclosing section: the latest section tag opened before this array */
    const char *sec = NULL, *best = NULL;
    for (size_t s = 0; s < sizeof sections / sizeof *sections; s++) {
      char open[32];
      snprintf(open, sizeof open, "<%s", sections[s]);
      for (const char *q = pcend; (q = find_in(q, t, open)) != NULL; q++) {
        char nx = q[strlen(open)];
        if ((nx == ' ' || nx == '>' || nx == '\n' || nx == '/') && (!best || q > best)) {
          best = q;
          sec = sections[s];
        }
      }
    }
    char name[128] = "", type[32] = "", fmt[32] = "", nc[16] = "1", os[32] = "";
    get_attr(t, te, "Name", name, sizeof name);
    if (!sec || get_attr(t, te, "type", type, sizeof type)) return *why = "DataArray without section or type", -1;
    get_attr(t, te, "NumberOfComponents", nc, sizeof nc);
    for (size_t k = 0; k < nwant; k++) {
      if (strcmp(want[k].section, sec) || (want[k].name && strcmp(want[k].name, name))) continue;
      if (want[k].found) return *why = "duplicate DataArray", -1;
      if (strcmp(type, want[k].type) || atoi(nc) != want[k].ncomp)
        return *why = "DataArray has an unexpected type or component count", -1;
      if (get_attr(t, te, "format", fmt, sizeof fmt) || strcmp(fmt, "appended") ||
          get_attr(t, te, "offset", os, sizeof os) || parse_size(os, UINT64_MAX, &want[k].offset))
        return *why = "DataArray is not format=\"appended\" with a valid offset", -1;
      want[k].found = 1;
    }
  }
  for (size_t k = 0; k < nreq; k++)
    if (!want[k].found) return *why = "missing Points, connectivity, offsets, types or region array", -1;
  return 0;
}

/* The reader wants the writer's arrays (A_*), the first five of them required. */
enum { A_REQUIRED = A_DIH };

/* The appended arrays decoded into out (points, region, boundary) and the scratch arrays, then
 * checked: tetrahedra only, offsets of tetrahedra, indices in range, finite points. 0, or -1
 * with *why. */
static int read_cells(struct file *f, const struct arr *want, uint64_t nv, uint64_t nt, struct tetmesh *out,
                      int64_t *conn, int64_t *offs, uint8_t *types, double *dih, const char **why)
{
  int32_t *reg32 = (int32_t *)out->region; /* int is 32-bit on every supported platform */
  _Static_assert(sizeof(int) == 4, "int must be 32-bit");
  if (read_array(f, want[A_POINTS].offset, out->xyz, 3 * nv * sizeof(double), why) ||
      read_array(f, want[A_CONN].offset, conn, 4 * nt * sizeof *conn, why) ||
      read_array(f, want[A_OFFS].offset, offs, nt * sizeof *offs, why) ||
      read_array(f, want[A_TYPES].offset, types, nt, why) ||
      read_array(f, want[A_REGION].offset, reg32, nt * sizeof *reg32, why) ||
      (want[A_DIH].found && read_array(f, want[A_DIH].offset, dih, nt * sizeof *dih, why)) ||
      (want[A_BND].found && read_array(f, want[A_BND].offset, out->boundary, nv, why)))
    return -1;
  for (uint64_t i = 0; i < nt; i++) {
    if (types[i] != 10) return *why = "a cell is not a tetrahedron (type 10)", -1;
    if (offs[i] != (int64_t)(4 * (i + 1))) return *why = "cell offsets are not those of tetrahedra", -1;
  }
  for (uint64_t i = 0; i < 4 * nt; i++) {
    if (conn[i] < 0 || (uint64_t)conn[i] >= nv) return *why = "connectivity index out of range", -1;
    out->tet[i] = (int)conn[i];
  }
  for (uint64_t i = 0; i < 3 * nv; i++)
    if (out->xyz[i] != out->xyz[i] || out->xyz[i] > 1e300 || out->xyz[i] < -1e300)
      return *why = "non-finite point coordinate", -1;
  return 0;
}

int vtu_read(const char *path, struct tetmesh *out, double **min_dihedral, char *err, size_t errlen)
{
  struct file f = {0};
  int rc = 0;
  const char *why = NULL;
  int64_t *conn = NULL, *offs = NULL;
  uint8_t *types = NULL;
  double *dih = NULL;
  memset(out, 0, sizeof *out);
  if (min_dihedral) *min_dihedral = NULL;
  if (!little_endian()) return tp_fail(err, errlen, TP_ENOTSUP, "%s: %s", path, "big-endian host");
  if ((rc = slurp(path, &f, err, errlen))) goto fail;

  const char *xend, *vtend, *pcend;
  uint64_t nv, nt;
  struct arr want[A_N] = {
      [A_POINTS] = {"Points", NULL, "Float64", 3, 0, 0},   [A_CONN] = {"Cells", "connectivity", "Int64", 1, 0, 0},
      [A_OFFS] = {"Cells", "offsets", "Int64", 1, 0, 0},   [A_TYPES] = {"Cells", "types", "UInt8", 1, 0, 0},
      [A_REGION] = {"CellData", "region", "Int32", 1, 0, 0}, [A_DIH] = {"CellData", "min_dihedral", "Float64", 1, 0, 0},
      [A_BND] = {"PointData", "boundary", "UInt8", 1, 0, 0},
  };
  if (!(vtend = read_vtkfile(&f, &why))) goto bad;
  xend = f.p + f.xml_end;
  if (!(pcend = read_piece(vtend, xend, &nv, &nt, &why))) goto bad;
  if (find_arrays(pcend, xend, want, A_N, A_REQUIRED, &why)) goto bad;

  out->nv = (int)nv;
  out->nt = (int)nt;
  out->xyz = malloc(3 * nv * sizeof(double) + 1);
  out->tet = malloc(4 * nt * sizeof(int) + 1);
  out->region = malloc(nt * sizeof(int) + 1);
  out->boundary = calloc(nv + 1, 1);
  conn = malloc(4 * nt * sizeof *conn + 1);
  offs = malloc(nt * sizeof *offs + 1);
  types = malloc(nt + 1);
  dih = malloc(nt * sizeof *dih + 1);
  if (!out->xyz || !out->tet || !out->region || !out->boundary || !conn || !offs || !types ||
      !dih) {
    rc = tp_fail(err, errlen, TP_ENOMEM, "%s: %s", path, "out of memory");
    goto fail;
  }
  if (read_cells(&f, want, nv, nt, out, conn, offs, types, dih, &why)) goto bad;
  if (min_dihedral && want[A_DIH].found) {
    *min_dihedral = dih;
    dih = NULL;
  }
  goto done;

bad:
  rc = tp_fail(err, errlen, TP_EVTU, "%s: %s", path, why);
fail:
  tetmesh_free(out);
done:
  free(f.p);
  free(conn);
  free(offs);
  free(types);
  free(dih);
  return rc;
}
