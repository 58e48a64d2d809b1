/* off: OFF read and write (see off.h). The whole file is read into memory (through zlib, which
 * reads plain files too) and tokenised in place; counts are bounded by the text size before
 * anything is allocated. */
#include "off.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <zlib.h>

#include "surf.h"
#include "tp_err.h"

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

int off_read(const char *path, struct surface *out, char *err, size_t errlen)
{
  char *text = NULL;
  size_t n = 0, cap = 1 << 20;
  int rc = 0;
  memset(out, 0, sizeof *out);
  gzFile g = gzopen(path, "rb");
  if (!g) return tp_fail(err, errlen, errno == ENOENT ? TP_ENOENT : TP_EIO, "%s: %s", path, strerror(errno));
  text = malloc(cap + 1);
  if (!text) {
    gzclose(g);
    return tp_fail(err, errlen, TP_ENOMEM, "%s: %s", path, "out of memory");
  }
  for (;;) {
    if (n == cap) {
      if (cap > ((size_t)1 << 33)) {
        rc = tp_fail(err, errlen, TP_EOFF, "%s: %s", path, "file larger than 8 GiB");
        goto fail;
      }
      char *p = realloc(text, 2 * cap + 1);
      if (!p) {
        rc = tp_fail(err, errlen, TP_ENOMEM, "%s: %s", path, "out of memory");
        goto fail;
      }
      text = p;
      cap *= 2;
    }
    int k = gzread(g, text + n, (unsigned)(cap - n > (1u << 30) ? (1u << 30) : cap - n));
    if (k < 0) {
      rc = tp_fail(err, errlen, TP_EIO, "%s: %s", path, "read or decompression error");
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
    rc = tp_fail(err, errlen, TP_EOFF, "%s: %s", path, "does not start with OFF");
    goto fail;
  }
  /* Each vertex needs at least 6 characters and each face 8: bound counts by the text size
   * before allocating anything. */
  if (tok_long(&t, 0, (long)(n / 6 + 1), &nv) || tok_long(&t, 0, (long)(n / 8 + 1), &nf) ||
      tok_long(&t, 0, LONG_MAX, &ne) || nv > INT_MAX / 3 || nf > INT_MAX / 3) {
    rc = tp_fail(err, errlen, TP_EOFF, "%s: %s", path, "invalid vertex/face/edge counts");
    goto fail;
  }
  out->nv = (int)nv;
  out->xyz = malloc((size_t)(3 * nv + 1) * sizeof(double));
  size_t tcap = (size_t)nf + 16;
  out->tri = malloc(3 * tcap * sizeof(int));
  if (!out->xyz || !out->tri) {
    rc = tp_fail(err, errlen, TP_ENOMEM, "%s: %s", path, "out of memory");
    goto fail;
  }
  for (long i = 0; i < 3 * nv; i++)
    if (tok_double(&t, &out->xyz[i])) {
      rc = tp_fail(err, errlen, TP_EOFF, "%s: line %ld: bad or missing coordinate of vertex %ld", path, t.line, i / 3);
      goto fail;
    }
  size_t nt = 0;
  for (long f = 0; f < nf; f++) {
    long k, v[3], first = 0, prev = 0;
    if (tok_long(&t, 3, 1 << 20, &k)) {
      rc = tp_fail(err, errlen, TP_EOFF, "%s: line %ld: face %ld: bad corner count", path, t.line, f);
      goto fail;
    }
    for (long c = 0; c < k; c++) {
      if (tok_long(&t, 0, nv - 1, &v[0])) {
        rc = tp_fail(err, errlen, TP_EOFF, "%s: line %ld: face %ld: bad vertex index", path, t.line, f);
        goto fail;
      }
      if (c == 0) first = v[0];
      if (c >= 2) { /* fan (first, prev, v) */
        if (nt == tcap) {
          int *p = realloc(out->tri, 3 * (tcap *= 2) * sizeof(int));
          if (!p) {
            rc = tp_fail(err, errlen, TP_ENOMEM, "%s: %s", path, "out of memory");
            goto fail;
          }
          out->tri = p;
        }
        if (nt >= (size_t)INT_MAX / 3) {
          rc = tp_fail(err, errlen, TP_EOFF, "%s: %s", path, "too many triangles");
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
  return n > 3 && strcasecmp(p + n - 3, ".gz") == 0;
}

int off_write(const char *path, const struct surface *s, char *err, size_t errlen)
{
  int gz = ends_gz(path), ok = 1;
  gzFile g = NULL;
  FILE *f = NULL;
  if (gz) g = gzopen(path, "wb6");
  else f = fopen(path, "w");
  if (!g && !f) return tp_fail(err, errlen, TP_EIO, "%s: %s", path, strerror(errno));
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
  /* The frame as the last line: TetGen and meshio read OFF by counts and take no comment between
   * the header and the faces, but ignore what follows the last face. */
  if (ok) PUT("%s\n", OFF_FRAME_COMMENT);
#undef PUT
  if (gz) ok = (gzclose(g) == Z_OK) && ok;
  else ok = (fclose(f) == 0) && ok;
  return ok ? 0 : tp_fail(err, errlen, TP_EIO, "%s: %s", path, "write failed");
}
