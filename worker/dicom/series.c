/* series: assembly of DICOM files into one volume with exact geometry (see series.h for the
 * rules). The reading itself is dcm.h's; this file only decides which image goes where.
 *
 * DESIGN
 * - Two passes: headers of every file first (dcm_open: one DCMTK parse, a pruned handle, the pixel
 *   data left on disk), then each needed file decoded once from its handle, straight into its slots
 *   of the volume, and its handle closed. Both passes run on a few threads (files are independent;
 *   tpool_for). Peak memory is the output volume plus one file's decoded frames per thread, not the
 *   whole series twice. With a sink (series_opts.sink) and one image per file, pass 2 instead
 *   decodes one plane at a time in volume order and hands it over: the volume is never held, peak
 *   memory is the handles plus one plane.
 * - The same SOPInstanceUID given twice (a directory and a file in it) is read once.
 * - An "image" is one 2-D picture with its own position: a single-frame file, one frame of a
 *   multi-frame file, or one tile of a Siemens mosaic. Stacks and sorting work on images.
 * - Positions are compared along the slice normal n = row x column of ImageOrientationPatient:
 *   z = n . IPP. Two images are "at the same position" when their z differ by less than 1e-3 mm. */
#include "series.h"

#include <dirent.h>
#include <errno.h>
#include <malloc.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "dcm.h"
#include "tp_err.h"
#include "tpool.h"

#define SAME_POS_MM 1e-3 /* two images closer than this along the normal share a position */
#define IOP_TOL 1e-3     /* direction cosines that differ more belong to another orientation */
#define MAX_FILES 100000
#define MAX_DEPTH 8

struct file_ent {
  char *path;         /* owned */
  struct dcm_file h;  /* header only (pixels NULL) */
  struct dcm_handle *dh; /* owned: dcm_close; decodes without a second parse */
};

struct image {
  int file;           /* index into files */
  int sub;            /* frame of a multi-frame file, or tile of a mosaic, else 0 */
  double pos[3];      /* position of its first voxel (LPS mm) */
  double z;           /* pos . normal */
  int echo, temporal, acq, rank; /* stack key; acq and rank DCM_NONE / 0 unless needed */
  const char *itype;  /* borrowed from the file's header */
  int inst;           /* InstanceNumber (DCM_NONE) */
  int stack;          /* stack index after splitting */
  int k;              /* slice index in its stack after sorting */
};

struct paths {
  char **v;
  int n, cap;
};

/* files are independent, decoding is the bulk of the time: a parallel loop over them (tpool.h),
 * at most SERIES_MAX_THREADS */
static int pfor_run(int n, int threads, int (*fn)(void *, int, char *, size_t), void *ctx, char *err, size_t errlen)
{
  if (threads > SERIES_MAX_THREADS) threads = SERIES_MAX_THREADS;
  return tpool_for(n, threads, fn, ctx, err, errlen);
}

void series_opts_default(struct series_opts *o)
{
  memset(o, 0, sizeof *o);
  o->spacing_tol = 0.01;
}

/* ---- inputs ---- */

static int paths_add(struct paths *p, const char *s)
{
  if (p->n >= MAX_FILES) return TP_ERANGE;
  if (p->n == p->cap) {
    int cap = p->cap ? 2 * p->cap : 64;
    char **v = realloc(p->v, (size_t)cap * sizeof *v);
    if (!v) return TP_ENOMEM;
    p->v = v;
    p->cap = cap;
  }
  p->v[p->n] = strdup(s);
  if (!p->v[p->n]) return TP_ENOMEM;
  p->n++;
  return 0;
}

static void paths_free(struct paths *p)
{
  for (int i = 0; i < p->n; i++) free(p->v[i]);
  free(p->v);
  memset(p, 0, sizeof *p);
}

static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

/* Regular files under dir (not following directory symlinks), hidden names and DICOMDIR skipped. */
static int walk(const char *dir, int depth, struct paths *p, char *err, size_t errlen)
{
  DIR *d = opendir(dir);
  if (!d) return tp_fail(err, errlen, errno == ENOENT ? TP_ENOENT : TP_EIO, "%s: %s", dir, strerror(errno));
  struct paths local = {0};
  int rc = 0;
  struct dirent *e;
  while ((e = readdir(d))) {
    if (e->d_name[0] == '.' || !strcmp(e->d_name, "DICOMDIR")) continue;
    size_t n = strlen(dir) + strlen(e->d_name) + 2;
    char *full = malloc(n);
    if (!full) { rc = TP_ENOMEM; break; }
    snprintf(full, n, "%s/%s", dir, e->d_name);
    struct stat st;
    if (lstat(full, &st) == 0 && S_ISDIR(st.st_mode)) {
      if (depth < MAX_DEPTH) rc = paths_add(&local, full); /* walked after sorting */
    } else if (stat(full, &st) == 0 && S_ISREG(st.st_mode)) {
      rc = paths_add(&local, full);
    }
    free(full);
    if (rc) break;
  }
  closedir(d);
  if (rc) {
    paths_free(&local);
    return tp_fail(err, errlen, rc, "%s: %s", dir, tp_strerror(rc));
  }
  if (local.n > 1) qsort(local.v, (size_t)local.n, sizeof *local.v, cmp_str);
  for (int i = 0; i < local.n && !rc; i++) {
    struct stat st;
    if (lstat(local.v[i], &st) == 0 && S_ISDIR(st.st_mode)) rc = walk(local.v[i], depth + 1, p, err, errlen);
    else {
      rc = paths_add(p, local.v[i]);
      if (rc) tp_fail(err, errlen, rc, "%s: too many files", dir);
    }
  }
  paths_free(&local);
  return rc;
}

/* ---- small vector helpers ---- */
static double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static void cross3(const double a[3], const double b[3], double c[3])
{
  c[0] = a[1] * b[2] - a[2] * b[1];
  c[1] = a[2] * b[0] - a[0] * b[2];
  c[2] = a[0] * b[1] - a[1] * b[0];
}
static double norm3(const double a[3]) { return sqrt(dot3(a, a)); }

static int cmp_int(int a, int b) { return a < b ? -1 : a > b; }

/* Stack key, then position, then instance, then file: a total order. */
static int cmp_key(const struct image *a, const struct image *b)
{
  int c;
  if ((c = cmp_int(a->echo, b->echo))) return c;
  if ((c = cmp_int(a->temporal, b->temporal))) return c;
  if ((c = strcmp(a->itype, b->itype))) return c;
  if ((c = cmp_int(a->acq, b->acq))) return c;
  return cmp_int(a->rank, b->rank);
}
static int cmp_image(const void *pa, const void *pb)
{
  const struct image *a = pa, *b = pb;
  int c = cmp_key(a, b);
  if (c) return c;
  if (a->z < b->z) return -1;
  if (a->z > b->z) return 1;
  if ((c = cmp_int(a->inst, b->inst))) return c;
  if ((c = cmp_int(a->file, b->file))) return c;
  return cmp_int(a->sub, b->sub);
}
static int cmp_pos_inst(const void *pa, const void *pb)
{
  const struct image *a = pa, *b = pb;
  int c = cmp_key(a, b);
  if (c) return c;
  if (fabs(a->z - b->z) >= SAME_POS_MM) return a->z < b->z ? -1 : 1;
  if ((c = cmp_int(a->inst, b->inst))) return c;
  if ((c = cmp_int(a->file, b->file))) return c;
  return cmp_int(a->sub, b->sub);
}

/* Whether the (sorted) images [lo, hi) repeat a position. */
static int has_dups(const struct image *im, int lo, int hi)
{
  for (int i = lo + 1; i < hi; i++)
    if (fabs(im[i].z - im[i - 1].z) < SAME_POS_MM) return 1;
  return 0;
}

static int same_iop(const double a[6], const double b[6])
{
  for (int c = 0; c < 6; c++)
    if (fabs(a[c] - b[c]) > IOP_TOL) return 0;
  return 1;
}

static int median_cmp(const void *a, const void *b)
{
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

struct hdr_ctx {
  struct paths *paths;
  struct file_ent *files;
  int *status;
  const char *const *inputs;
  int ninputs;
};

/* 1 if the file has the 128-byte preamble and "DICM" of DICOM Part 10 */
static int has_dicm_prefix(const char *path)
{
  char b[132];
  FILE *f = fopen(path, "rb");
  if (!f) return 0;
  size_t n = fread(b, 1, sizeof b, f);
  fclose(f);
  return n == sizeof b && !memcmp(b + 128, "DICM", 4);
}

/* Pass 1 for file i. Inside a directory a stray README is not an error (status TP_ENOTDICOM,
 * skipped); an explicitly named file that is not DICOM is. */
static int read_header(void *ctx, int i, char *why, size_t whylen)
{
  struct hdr_ctx *c = ctx;
  const char *path = c->paths->v[i];
  int r = dcm_open(path, &c->files[i].h, &c->files[i].dh, why, whylen);
  c->status[i] = r;
  if (r == TP_ENOTDICOM) {
    int named = 0;
    for (int a = 0; a < c->ninputs; a++) named |= !strcmp(c->inputs[a], path);
    if (!named) return 0;
    /* in the user's terms, not DCMTK's stream error: a file without the DICM prefix whose bytes
     * do not parse as a dataset either (a file with the prefix keeps DCMTK's detail) */
    if (!has_dicm_prefix(path)) tp_fail(why, whylen, r, "%s: not a DICOM file (no DICM prefix, no parsable dataset)", path);
  }
  return r;
}

struct dec_ctx {
  struct file_ent *files;
  const struct image *im;
  const int *order;     /* image indices grouped by file */
  const int *grp;       /* group g: order[grp[g] .. grp[g + 1]) */
  int nt, ns, rows, cols, grid;
  float *dst;
  int inverted;         /* set when a MONOCHROME1 file was inverted (benign race: only ever set to 1) */
};

static int is_inverted(const struct dcm_file *px)
{
  return !px->has_rescale && !px->frame_slope && !strcmp(px->photometric, "MONOCHROME1");
}

/* One image of a decoded file into its rows x cols plane o, eq. 1 with the image's own Rescale
 * (per frame in enhanced multi-frame files); MONOCHROME1 without a Rescale inverted to
 * MONOCHROME2 sense: max + min - v over the stored range. */
static void place_image(const struct dcm_file *px, const struct image *im, int rows, int cols, int grid, float *o)
{
  const int invert = is_inverted(px);
  const double inv_max = px->pixel_rep ? -1.0 : (double)((1ull << px->bits_stored) - 1);
  const size_t plane = (size_t)rows * (size_t)cols;
  const int fr = px->mosaic_slices > 0 ? 0 : im->sub;
  const double slope = px->frame_slope ? px->frame_slope[fr] : px->slope;
  const double inter = px->frame_slope ? px->frame_intercept[fr] : px->intercept;
  const int identity = !invert && slope == 1.0 && inter == 0.0;
  for (int j = 0; j < rows; j++) {
    const int32_t *src;
    if (px->mosaic_slices > 0)
      src = px->pixels + (size_t)((im->sub / grid) * rows + j) * (size_t)px->cols + (size_t)((im->sub % grid) * cols);
    else
      src = px->pixels + plane * (size_t)im->sub + (size_t)j * cols;
    float *row = o + (size_t)j * cols;
    if (identity)
      for (int i = 0; i < cols; i++) row[i] = (float)src[i];
    else
      for (int i = 0; i < cols; i++) {
        double v = invert ? inv_max - src[i] : (double)src[i];
        row[i] = (float)(v * slope + inter);
      }
  }
}

/* Decode file fe's pixels into px (its attributes copied from fe->h: frame_ipp, frame_slope and
 * frame_intercept stay borrowed from it; px->pixels is the caller's to free). Each file is decoded
 * once: its handle (and DCMTK's copy of the pixel data) is dropped here, so that the series' raw
 * pixels never pile up beside the volume. On failure nothing is left to free. */
static int decode_file(struct file_ent *fe, struct dcm_file *px, char *why, size_t whylen)
{
  *px = fe->h;
  px->pixels = NULL;
  int r = dcm_decode(fe->dh, px, why, whylen);
  dcm_close(fe->dh);
  fe->dh = NULL;
  if (r) {
    free(px->pixels);
    px->pixels = NULL;
  }
  return r;
}

/* Pass 2 for one file: decode once, place each of its images in its slot, eq. 1 applied. */
static int decode_group(void *ctx, int g, char *why, size_t whylen)
{
  struct dec_ctx *c = ctx;
  const int a = c->grp[g], b = c->grp[g + 1];
  int needed = 0;
  for (int q = a; q < b; q++) needed |= c->im[c->order[q]].stack < c->nt;
  if (!needed) return 0;
  struct dcm_file px;
  int r = decode_file(&c->files[c->im[c->order[a]].file], &px, why, whylen);
  if (r) return r;
  const int invert = is_inverted(&px);
  if (invert) c->inverted = 1;
  const size_t plane = (size_t)c->rows * (size_t)c->cols;
  for (int q = a; q < b; q++) {
    const struct image *im = &c->im[c->order[q]];
    if (im->stack >= c->nt) continue;
    place_image(&px, im, c->rows, c->cols, c->grid, c->dst + plane * ((size_t)im->k + (size_t)c->ns * (size_t)im->stack));
  }
  free(px.pixels);
  return 0;
}

/* Streaming: plane base + i (image im[base + i], its file holding only it, no mosaic) decoded
 * and converted in place: the int32 stored values become the plane's floats in the same buffer
 * (the same arithmetic as place_image), planes[i] owns it. */
struct stream_ctx {
  struct file_ent *files;
  const struct image *im;
  int base, rows, cols;
  float **planes;
  int inverted;
};

/* int32 values into floats, in place (the same 4 bytes each): blocks through a local buffer, so
 * that the loops vectorise without type punning */
#if defined(__GNUC__) && !defined(__clang__)
__attribute__((optimize("O3")))
#endif
static void ints_to_floats(int32_t *p, size_t n)
{
  for (size_t off = 0; off < n; off += 256) {
    size_t m = n - off < 256 ? n - off : 256;
    float t[256];
    for (size_t k = 0; k < m; k++) t[k] = (float)p[off + k];
    memcpy(p + off, t, m * sizeof(float));
  }
}

static int decode_plane(void *ctx, int i, char *why, size_t whylen)
{
  struct stream_ctx *c = ctx;
  const struct image *im = &c->im[c->base + i];
  struct dcm_file px;
  int r = decode_file(&c->files[im->file], &px, why, whylen);
  if (r) return r;
  const int invert = is_inverted(&px);
  if (invert) c->inverted = 1;
  const double inv_max = px.pixel_rep ? -1.0 : (double)((1ull << px.bits_stored) - 1);
  const double slope = px.frame_slope ? px.frame_slope[0] : px.slope;
  const double inter = px.frame_slope ? px.frame_intercept[0] : px.intercept;
  const int identity = !invert && slope == 1.0 && inter == 0.0;
  const size_t n = (size_t)c->rows * (size_t)c->cols;
  if (identity) ints_to_floats(px.pixels, n);
  else {
    unsigned char *b = (unsigned char *)px.pixels; /* int32 in, float out, one element at a time */
    for (size_t k = 0; k < n; k++) {
      int32_t s;
      memcpy(&s, b + 4 * k, 4);
      double v = invert ? inv_max - s : (double)s;
      float o = (float)(v * slope + inter);
      memcpy(b + 4 * k, &o, 4);
    }
  }
  c->planes[i] = (float *)(void *)px.pixels;
  return 0;
}

static int cmp_sop(const void *pa, const void *pb, void *ctx) /* qsort_r (glibc) */
{
  const struct file_ent *files = ctx;
  int a = *(const int *)pa, b = *(const int *)pb;
  int c = strcmp(files[a].h.sop_uid, files[b].h.sop_uid);
  return c ? c : (a > b) - (a < b); /* stable: the first given is kept */
}

/* ---- the engine ---- */

/* The engine's state, shared by its stages: series_load runs them in order, each fills in what
 * the next one reads, and one exit path frees it (load_free). */
struct load {
  const struct series_opts *opts; /* borrowed */
  struct series_report *rep;      /* borrowed */
  char *err;                      /* borrowed: the caller's message buffer */
  size_t errlen;
  int threads;                    /* threads for the loops over files */
  struct paths paths;             /* owned: the candidate files */
  int *status;                    /* owned: per path, nonzero when the file was skipped */
  struct file_ent *files;         /* owned: the DICOM files kept, nfiles of them */
  int nfiles;
  struct image *im;               /* owned: nim images, sorted into stacks */
  int nim;
  double rowd[3], cold[3], nrm[3]; /* unit row, column and slice-normal directions */
  int rows, cols, grid, per_file; /* one image's size; the mosaic grid (1 if none); images per file */
  int ns, nt;                     /* slices per stack; stacks loaded */
  int resample;                   /* non-uniform slice steps: resample along the normal */
  double m[4][4];                 /* ijk -> LPS of the output */
};

static void load_free(struct load *L)
{
  free(L->status);
  free(L->im);
  for (int i = 0; i < L->nfiles; i++) {
    free(L->files[i].path);
    dcm_file_free(&L->files[i].h);
    dcm_close(L->files[i].dh);
  }
  free(L->files);
  paths_free(&L->paths);
}

/* 1. inputs -> file paths; explicit files are errors when unreadable, directory entries that are
 *    not DICOM are skipped later. */
static int gather_inputs(struct load *L, const char *const *inputs, int ninputs)
{
  char *err = L->err;
  size_t errlen = L->errlen;
  int rc;
  for (int i = 0; i < ninputs; i++) {
    struct stat st;
    if (stat(inputs[i], &st) != 0)
      return tp_fail(err, errlen, errno == ENOENT ? TP_ENOENT : TP_EIO, "%s: %s", inputs[i], strerror(errno));
    if (S_ISDIR(st.st_mode)) {
      if ((rc = walk(inputs[i], 0, &L->paths, err, errlen))) return rc;
    } else {
      if ((rc = paths_add(&L->paths, inputs[i]))) return tp_fail(err, errlen, rc, "%s", tp_strerror(rc));
    }
  }
  if (L->paths.n == 0) return tp_fail(err, errlen, TP_ENOENT, "no files in the input");
  return 0;
}

/* The same instance given twice (a directory and a file in it, or a copy): keep the first. */
static int drop_duplicates(struct load *L)
{
  struct file_ent *files = L->files;
  int nfiles = L->nfiles;
  int *ord = malloc((size_t)nfiles * sizeof *ord);
  if (!ord) return tp_fail(L->err, L->errlen, TP_ENOMEM, "out of memory");
  for (int i = 0; i < nfiles; i++) ord[i] = i;
  qsort_r(ord, (size_t)nfiles, sizeof *ord, cmp_sop, files);
  for (int i = 1; i < nfiles; i++) {
    struct file_ent *a = &files[ord[i - 1]], *b = &files[ord[i]];
    if (b->h.sop_uid[0] && !strcmp(a->h.sop_uid, b->h.sop_uid)) {
      free(b->path);
      b->path = NULL; /* marked; dropped below */
      ord[i] = ord[i - 1]; /* compare the next against the kept one */
      L->rep->nduplicates++;
    }
  }
  free(ord);
  int k = 0;
  for (int i = 0; i < nfiles; i++) {
    if (!files[i].path) {
      dcm_file_free(&files[i].h);
      dcm_close(files[i].dh);
      continue;
    }
    files[k++] = files[i];
  }
  L->nfiles = k;
  return 0;
}

/* 2. headers, in parallel (each file's parse is independent); the files that are not DICOM
 *    skipped, duplicates dropped */
static int read_headers(struct load *L, const char *const *inputs, int ninputs)
{
  char *err = L->err;
  size_t errlen = L->errlen;
  struct paths *paths = &L->paths;
  int rc;
  L->files = calloc((size_t)paths->n, sizeof *L->files);
  L->status = calloc((size_t)paths->n, sizeof *L->status);
  if (!L->files || !L->status) return tp_fail(err, errlen, TP_ENOMEM, "out of memory");
  struct file_ent *files = L->files;
  struct hdr_ctx hc = {paths, files, L->status, inputs, ninputs};
  rc = pfor_run(paths->n, L->threads, read_header, &hc, err, errlen);
  if (rc) {
    for (int i = 0; i < paths->n; i++) { dcm_file_free(&files[i].h); dcm_close(files[i].dh); }
    free(files);
    L->files = NULL;
    return rc;
  }
  int nfiles = 0;
  for (int i = 0; i < paths->n; i++) {
    if (L->status[i]) { L->rep->nskipped++; continue; }
    files[nfiles] = files[i];
    files[nfiles].path = paths->v[i];
    paths->v[i] = NULL;
    nfiles++;
  }
  L->nfiles = nfiles;
  if (nfiles > 1 && (rc = drop_duplicates(L))) return rc;
  L->rep->nfiles = L->nfiles;
#ifdef __GLIBC__
  /* Parsing left the heap full of freed header objects between the small handles that survive;
   * give those pages back before the volume is allocated (peak memory is a budgeted quantity). */
  malloc_trim(0);
#endif
  if (L->nfiles == 0) return tp_fail(err, errlen, TP_ENOTDICOM, "no DICOM files in the input (%d skipped)", L->rep->nskipped);
  return 0;
}

/* 2b. --series UID: only that series' files are kept; none of them: TP_ESERIES naming the
 *     series that are there (list_series's message after ours). */
static int list_series(struct load *L);
static int pick_series(struct load *L)
{
  const char *uid = L->opts->series_uid;
  if (!uid || !*uid) return 0;
  int k = 0;
  for (int i = 0; i < L->nfiles; i++) {
    if (strcmp(L->files[i].h.series_uid, uid) != 0) continue;
    struct file_ent t = L->files[k];
    L->files[k++] = L->files[i];
    L->files[i] = t;
  }
  if (k == 0) {
    int n = L->nfiles;
    list_series(L);
    if (L->err && L->errlen) {
      char *all = strdup(L->err);
      if (all) {
        snprintf(L->err, L->errlen, "--series %s: no file of that series in the input (%d DICOM files); %s", uid, n, all);
        free(all);
      }
    }
    return TP_ESERIES;
  }
  for (int i = k; i < L->nfiles; i++) {
    free(L->files[i].path);
    dcm_file_free(&L->files[i].h);
    dcm_close(L->files[i].dh);
  }
  L->nfiles = k;
  L->rep->nfiles = k;
  return 0;
}

/* The inputs hold several series: TP_ESERIES with each series listed (UID, modality, first
 * ImageType, files), in the order first met, so that the user can give one. */
/* Philips: the scanner's floating-point values (dcm.h: philips_scale_slope) by folding
 * (v RS + RI) / (RS SS) into each file's slope and intercept, per frame where the Rescale is. */
static void philips_precise(struct file_ent *files, int nfiles)
{
  for (int i = 0; i < nfiles; i++) {
    struct dcm_file *h = &files[i].h;
    const double ss = h->philips_scale_slope;
    if (!(ss > 0)) continue;
    h->intercept /= h->slope * ss;
    h->slope = 1.0 / ss;
    for (int k = 0; h->frame_slope && k < h->frames; k++) {
      h->frame_intercept[k] /= h->frame_slope[k] * ss;
      h->frame_slope[k] = 1.0 / ss;
    }
  }
}

static int list_series(struct load *L)
{
  size_t k = 0;
  int shown = 0, nser = 0;
  char *err = L->err;
  size_t errlen = L->errlen;
  if (!err || !errlen) return TP_ESERIES;
  for (int i = 0; i < L->nfiles; i++) {
    const struct dcm_file *h = &L->files[i].h;
    int first = 1, count = 0;
    for (int q = 0; q < L->nfiles; q++) {
      int same = !strcmp(L->files[q].h.series_uid, h->series_uid);
      if (same && q < i) first = 0;
      count += same;
    }
    if (!first) continue;
    nser++;
    if (k + 300 < errlen && shown < 16) {
      char num[24] = "", desc[80] = "";
      if (h->series_number != DCM_NONE) snprintf(num, sizeof num, "series %d, ", h->series_number);
      if (h->series_description[0]) snprintf(desc, sizeof desc, "\"%s\", ", h->series_description);
      k += (size_t)snprintf(err + k, errlen - k, "%s%s (%s%s%s, %s, %d file%s)", shown ? "; " : "",
                            h->series_uid[0] ? h->series_uid : "(no SeriesInstanceUID)", num, desc,
                            h->modality[0] ? h->modality : "?", h->image_type[0] ? h->image_type : "no ImageType", count,
                            count == 1 ? "" : "s");
      shown++;
    }
  }
  char head[96];
  snprintf(head, sizeof head, "the input holds %d series; give one (--series UID, or its directory or files): ", nser);
  size_t hl = strlen(head);
  if (hl + k + 1 > errlen) k = errlen - hl - 1;
  memmove(err + hl, err, k);
  memcpy(err, head, hl);
  err[hl + k] = 0;
  if (shown < nser && hl + k + 8 < errlen) snprintf(err + hl + k, errlen - hl - k, "; ...");
  return TP_ESERIES;
}

/* 3. one series, one orientation, one image size; the directions of the first image */
static int check_series(struct load *L)
{
  char *err = L->err;
  size_t errlen = L->errlen;
  struct series_report *rep = L->rep;
  const struct file_ent *files = L->files;
  int nfiles = L->nfiles;
  const struct dcm_file *h0 = &files[0].h;
  for (int i = 1; i < nfiles; i++) {
    const struct dcm_file *h = &files[i].h;
    if (strcmp(h->series_uid, h0->series_uid)) return list_series(L);
    if (h->rows != h0->rows || h->cols != h0->cols || h->mosaic_slices != h0->mosaic_slices)
      return tp_fail(err, errlen, TP_ESERIES, "image size differs within the series: %s is %dx%d, %s is %dx%d", files[0].path,
                     h0->cols, h0->rows, files[i].path, h->cols, h->rows);
  }
  snprintf(rep->tsuid, sizeof rep->tsuid, "%s", h0->tsuid);
  snprintf(rep->modality, sizeof rep->modality, "%s", h0->modality);
  snprintf(rep->photometric, sizeof rep->photometric, "%s", h0->photometric);
  snprintf(rep->series_uid, sizeof rep->series_uid, "%s", h0->series_uid);
  rep->rescaled = h0->has_rescale;
  rep->slope = h0->slope;
  rep->intercept = h0->intercept;
  rep->philips_scale_slope = h0->philips_scale_slope;
  rep->scaling = h0->philips_scale_slope > 0 ? (L->opts->philips_display ? "philips-display" : "philips-precise")
                 : h0->has_rescale ? "rescale" : "none";
  if (!L->opts->philips_display) philips_precise(L->files, nfiles);
  rep->has_window = h0->has_window;
  rep->window_center = h0->window_center;
  rep->window_width = h0->window_width;
  for (int i = 0; i < nfiles; i++) {
    const struct dcm_file *h = &files[i].h;
    if (!h->has_iop || !h->has_ipp || !h->has_spacing)
      return tp_fail(err, errlen, TP_EGEOMETRY, "%s: %s missing: the image cannot be placed in patient space", files[i].path,
                     !h->has_iop ? "ImageOrientationPatient" : !h->has_ipp ? "ImagePositionPatient" : "PixelSpacing");
    if (!same_iop(h->iop, h0->iop))
      return tp_fail(err, errlen, TP_ESERIES, "orientation differs within the series (%s vs %s): a localizer or a second plane mixed in",
                     files[0].path, files[i].path);
    if (fabs(h->pixel_spacing[0] - h0->pixel_spacing[0]) > 1e-4 || fabs(h->pixel_spacing[1] - h0->pixel_spacing[1]) > 1e-4)
      return tp_fail(err, errlen, TP_ESERIES, "PixelSpacing differs within the series (%s vs %s)", files[0].path, files[i].path);
  }
  double *rowd = L->rowd, *cold = L->cold, *nrm = L->nrm;
  for (int c = 0; c < 3; c++) { rowd[c] = h0->iop[c]; cold[c] = h0->iop[3 + c]; }
  double lr = norm3(rowd), lc = norm3(cold);
  if (!(lr > 0.5 && lr < 1.5 && lc > 0.5 && lc < 1.5) || fabs(dot3(rowd, cold)) > 0.01 ||
      !(h0->pixel_spacing[0] > 0 && h0->pixel_spacing[1] > 0))
    return tp_fail(err, errlen, TP_EGEOMETRY, "%s: ImageOrientationPatient is not two orthogonal unit vectors, or PixelSpacing is not positive",
                   files[0].path);
  for (int c = 0; c < 3; c++) { rowd[c] /= lr; cold[c] /= lc; }
  cross3(rowd, cold, nrm);
  double ln = norm3(nrm);
  for (int c = 0; c < 3; c++) nrm[c] /= ln;
  return 0;
}

/* 4. images: files, frames, mosaic tiles, each with its position */
static int list_images(struct load *L)
{
  char *err = L->err;
  size_t errlen = L->errlen;
  const struct file_ent *files = L->files;
  int nfiles = L->nfiles;
  const struct dcm_file *h0 = &files[0].h;
  const double *rowd = L->rowd, *cold = L->cold, *nrm = L->nrm;
  int rows = h0->rows, cols = h0->cols, grid = 1, per_file = h0->frames;
  if (h0->mosaic_slices > 0) {
    grid = (int)ceil(sqrt((double)h0->mosaic_slices));
    if (h0->frames != 1 || rows % grid || cols % grid)
      return tp_fail(err, errlen, TP_EPIXEL, "%s: mosaic of %d slices does not tile %dx%d", files[0].path, h0->mosaic_slices, cols, rows);
    rows /= grid;
    cols /= grid;
    per_file = h0->mosaic_slices;
    L->rep->mosaic = h0->mosaic_slices;
  } else if (h0->frames > 1) {
    L->rep->multiframe = h0->frames;
  }
  L->rows = rows;
  L->cols = cols;
  L->grid = grid;
  L->per_file = per_file;
  for (int i = 0; i < nfiles; i++)
    if (files[i].h.frames != h0->frames)
      return tp_fail(err, errlen, TP_ESERIES, "NumberOfFrames differs within the series (%s)", files[i].path);
  if ((size_t)nfiles * (size_t)per_file > 10000000u) return tp_fail(err, errlen, TP_ERANGE, "too many images");
  int nim = nfiles * per_file;
  struct image *im = L->im = calloc((size_t)nim, sizeof *im);
  if (!im) return tp_fail(err, errlen, TP_ENOMEM, "out of memory");
  L->nim = nim;
  for (int i = 0, n = 0; i < nfiles; i++) {
    const struct dcm_file *h = &files[i].h;
    double slice_normal[3] = {nrm[0], nrm[1], nrm[2]};
    double step = h->spacing_between > 0 ? h->spacing_between : h->slice_thickness;
    double p0[3] = {h->ipp[0], h->ipp[1], h->ipp[2]};
    if (h->mosaic_slices > 0) {
      /* The mosaic's IPP is that of the whole grid as one image; the first tile's corner is
       * half the grid's extra size further along each in-plane axis (Siemens' convention,
       * as dcm2niix corrects it). The CSA SliceNormalVector sets the direction of the stack. */
      for (int c = 0; c < 3; c++)
        p0[c] += rowd[c] * h->pixel_spacing[1] * (h->cols - cols) / 2.0 + cold[c] * h->pixel_spacing[0] * (h->rows - rows) / 2.0;
      if (h->has_csa_normal && dot3(h->csa_normal, nrm) < 0)
        for (int c = 0; c < 3; c++) slice_normal[c] = -nrm[c];
    }
    if ((h->mosaic_slices > 0 || (h->frames > 1 && !h->frame_ipp)) && !(step > 0))
      return tp_fail(err, errlen, TP_EGEOMETRY, "%s: multi-slice file without SpacingBetweenSlices or SliceThickness", files[i].path);
    for (int s = 0; s < per_file; s++, n++) {
      struct image *m = &im[n];
      m->file = i;
      m->sub = s;
      if (h->frame_ipp) memcpy(m->pos, h->frame_ipp + 3 * s, sizeof m->pos);
      else
        for (int c = 0; c < 3; c++) m->pos[c] = p0[c] + s * step * slice_normal[c];
      m->z = dot3(m->pos, nrm);
      m->echo = h->echo_number;
      m->temporal = h->temporal_position;
      m->itype = h->image_type;
      m->acq = DCM_NONE;
      m->rank = 0;
      m->inst = h->instance_number;
    }
  }
  L->rep->nimages = nim;
  return 0;
}

/* 5. stacks: primary key; AcquisitionNumber, then occurrence rank, only where positions repeat;
 *    each image's stack and slice index, the stacks' report */
static int split_stacks(struct load *L)
{
  char *err = L->err;
  size_t errlen = L->errlen;
  struct series_report *rep = L->rep;
  const struct file_ent *files = L->files;
  struct image *im = L->im;
  int nim = L->nim;
  qsort(im, (size_t)nim, sizeof *im, cmp_image);
  for (int lo = 0; lo < nim;) {
    int hi = lo + 1;
    while (hi < nim && !cmp_key(&im[lo], &im[hi])) hi++;
    if (has_dups(im, lo, hi)) {
      for (int i = lo; i < hi; i++) im[i].acq = files[im[i].file].h.acquisition_number;
      qsort(im + lo, (size_t)(hi - lo), sizeof *im, cmp_image);
      for (int a = lo; a < hi;) {
        int b = a + 1;
        while (b < hi && !cmp_key(&im[a], &im[b])) b++;
        if (has_dups(im, a, b)) {
          qsort(im + a, (size_t)(b - a), sizeof *im, cmp_pos_inst);
          for (int i = a; i < b;) {
            int j = i + 1;
            while (j < b && fabs(im[j].z - im[i].z) < SAME_POS_MM) j++;
            for (int r = i; r < j; r++) im[r].rank = r - i;
            i = j;
          }
        }
        a = b;
      }
    }
    lo = hi;
  }
  qsort(im, (size_t)nim, sizeof *im, cmp_image);
  int nstacks = 0;
  for (int i = 0; i < nim; i++) {
    if (i == 0 || cmp_key(&im[i - 1], &im[i])) {
      if (nstacks < SERIES_MAX_STACKS) {
        struct series_stack *s = &rep->stacks[nstacks];
        s->echo = im[i].echo;
        s->temporal = im[i].temporal;
        s->acquisition = files[im[i].file].h.acquisition_number;
        snprintf(s->image_type, sizeof s->image_type, "%s", im[i].itype);
      }
      nstacks++;
      im[i].k = 0;
    } else {
      im[i].k = im[i - 1].k + 1;
    }
    im[i].stack = nstacks - 1;
    if (nstacks - 1 < SERIES_MAX_STACKS) rep->stacks[nstacks - 1].nslices = im[i].k + 1;
  }
  rep->nstacks = nstacks;
  int ns = L->ns = rep->stacks[0].nslices;
  L->nt = L->opts->all_stacks ? nstacks : 1;
  if (has_dups(im, 0, ns))
    return tp_fail(err, errlen, TP_ESERIES, "two images at the same position that no attribute tells apart (%s, %s)",
                   files[im[0].file].path, files[im[1].file].path);
  if (L->opts->all_stacks) {
    if (nstacks > SERIES_MAX_STACKS) return tp_fail(err, errlen, TP_ERANGE, "more than %d stacks", SERIES_MAX_STACKS);
    for (int i = 0; i < nim; i++) {
      if (rep->stacks[im[i].stack].nslices != ns)
        return tp_fail(err, errlen, TP_ESERIES, "--all-stacks: stack %d has %d slices, the first %d", im[i].stack + 1,
                       rep->stacks[im[i].stack].nslices, ns);
      if (fabs(im[i].z - im[im[i].k].z) > 10 * SAME_POS_MM)
        return tp_fail(err, errlen, TP_ESERIES, "--all-stacks: stack %d is not at the first stack's positions", im[i].stack + 1);
    }
  }
  /* whether InstanceNumber order disagrees with the position order */
  for (int i = 1; i < ns; i++)
    if (im[i].inst != DCM_NONE && im[i - 1].inst != DCM_NONE && im[i].inst < im[i - 1].inst) rep->reordered = 1;
  return 0;
}

/* 6. slice steps (uniform, or resampled with --spacing) and the ijk -> LPS matrix */
static int slice_geometry(struct load *L)
{
  char *err = L->err;
  size_t errlen = L->errlen;
  struct series_report *rep = L->rep;
  const struct series_opts *opts = L->opts;
  const struct file_ent *files = L->files;
  const struct image *im = L->im;
  const double *nrm = L->nrm;
  int ns = L->ns;
  double kcol[3];
  if (ns == 1) {
    const struct dcm_file *h = &files[im[0].file].h;
    double step = h->spacing_between > 0 ? h->spacing_between : h->slice_thickness > 0 ? h->slice_thickness : 1.0;
    for (int c = 0; c < 3; c++) kcol[c] = nrm[c] * step;
    rep->step = rep->step_min = rep->step_max = step;
    rep->nslices = 1;
  } else {
    double *steps = malloc((size_t)(ns - 1) * sizeof *steps);
    if (!steps) return tp_fail(err, errlen, TP_ENOMEM, "out of memory");
    rep->step_min = INFINITY;
    rep->step_max = 0;
    int worst = 0;
    for (int i = 0; i + 1 < ns; i++) {
      steps[i] = im[i + 1].z - im[i].z;
      if (steps[i] < rep->step_min) rep->step_min = steps[i];
      if (steps[i] > rep->step_max) rep->step_max = steps[i];
    }
    double *sorted = malloc((size_t)(ns - 1) * sizeof *sorted);
    if (!sorted) { free(steps); return tp_fail(err, errlen, TP_ENOMEM, "out of memory"); }
    memcpy(sorted, steps, (size_t)(ns - 1) * sizeof *sorted);
    qsort(sorted, (size_t)(ns - 1), sizeof *sorted, median_cmp);
    double med = sorted[(ns - 1) / 2];
    free(sorted);
    double tol = fmax(opts->spacing_tol * med, 1e-3);
    double dev = 0;
    for (int i = 0; i + 1 < ns; i++)
      if (fabs(steps[i] - med) > dev) { dev = fabs(steps[i] - med); worst = i; }
    if (dev > tol) {
      rep->nonuniform = 1;
      if (!opts->resample_spacing) {
        int rc = tp_fail(err, errlen, TP_ESPACING,
                         "slice steps range from %.4g to %.4g mm (median %.4g): %.4g mm between the slices at %.4f and %.4f mm along the normal (%s, %s); "
                         "use --spacing to resample",
                         rep->step_min, rep->step_max, med, steps[worst], im[worst].z, im[worst + 1].z, files[im[worst].file].path,
                         files[im[worst + 1].file].path);
        free(steps);
        return rc;
      }
      L->resample = 1;
    }
    free(steps);
    rep->step = med;
    double d[3];
    for (int c = 0; c < 3; c++) d[c] = im[ns - 1].pos[c] - im[0].pos[c];
    double ld = norm3(d);
    double cosang = fmin(1.0, fabs(dot3(d, nrm)) / ld);
    rep->tilt_deg = acos(cosang) * 180.0 / M_PI;
    rep->tilted = rep->tilt_deg > 0.01;
    int nk = L->resample ? (int)floor((im[ns - 1].z - im[0].z) / med + 0.5) + 1 : ns;
    if (nk < 2) nk = 2;
    for (int c = 0; c < 3; c++) kcol[c] = d[c] / (nk - 1);
    if (L->resample) rep->step = (im[ns - 1].z - im[0].z) / (nk - 1);
    rep->nslices = nk;
  }
  const struct dcm_file *h0 = &files[0].h;
  vol_mat_identity(L->m);
  for (int c = 0; c < 3; c++) {
    L->m[c][0] = L->rowd[c] * h0->pixel_spacing[1];
    L->m[c][1] = L->cold[c] * h0->pixel_spacing[0];
    L->m[c][2] = kcol[c];
    L->m[c][3] = im[0].pos[c];
  }
  return 0;
}

/* 7'. streaming: plane p is image im[p] (stacks contiguous, each sorted by position), decoded and
 *     handed over in order: the volume is never whole */
static int decode_streaming(struct load *L)
{
  char *err = L->err;
  size_t errlen = L->errlen;
  const struct image *im = L->im;
  int ns = L->ns, nt = L->nt, rc = 0;
  int dim[4] = {L->cols, L->rows, ns, nt};
  for (int p = 0; p < ns * nt; p++)
    if (im[p].stack != p / ns || im[p].k != p % ns)
      return tp_fail(err, errlen, TP_EINTERNAL, "stream order: image %d is slice %d of stack %d", p, im[p].k, im[p].stack);
  const struct series_sink *sk = L->opts->sink;
  if ((rc = sk->begin(sk->ctx, dim, L->m, err, errlen))) return rc;
  /* One plane at a time, in order, on this thread: batches of one plane per thread went in
   * lock-step, each waiting for its slowest thread, and on a busy machine (the worker shares
   * it with the server and other jobs) were slower than one thread; they also held one
   * decoder's memory per thread. JPEG 2000, the one costly decoder, runs on OpenJPEG's own
   * threads instead (code-blocks in parallel). */
  int batch = 1, pthreads = 1;
  if (!strncmp(L->files[0].h.tsuid, "1.2.840.10008.1.2.4.9", 21) && L->threads > 1) dcm_set_j2k_threads(L->threads);
  struct stream_ctx sc = {L->files, L->im, 0, L->rows, L->cols, calloc((size_t)batch, sizeof(float *)), 0};
  if (!sc.planes) return tp_fail(err, errlen, TP_ENOMEM, "out of memory");
  for (int p = 0; p < ns * nt && !rc; p += batch) {
    int nb = ns * nt - p < batch ? ns * nt - p : batch;
    sc.base = p;
    rc = pfor_run(nb, pthreads, decode_plane, &sc, err, errlen);
    for (int i = 0; i < nb && !rc; i++) rc = sk->plane(sk->ctx, p + i, sc.planes[i], err, errlen);
    for (int i = 0; i < nb; i++) { free(sc.planes[i]); sc.planes[i] = NULL; }
  }
  free(sc.planes);
  dcm_set_j2k_threads(1);
  L->rep->monochrome1_inverted = sc.inverted;
  return rc;
}

/* 7. allocate dst (the acquired slices) and decode each file once into its slots, files in
 *    parallel; the files' handles are closed after */
static int decode_volume(struct load *L, struct volume *dst)
{
  char *err = L->err;
  size_t errlen = L->errlen;
  struct file_ent *files = L->files;
  const struct image *im = L->im;
  int nfiles = L->nfiles, nim = L->nim, rc;
  int dim[4] = {L->cols, L->rows, L->ns, L->nt};
  if ((rc = vol_alloc(dst, dim)))
    return tp_fail(err, errlen, rc, "volume %dx%dx%dx%d: %s", L->cols, L->rows, L->ns, L->nt, tp_strerror(rc));
  vol_mat_copy(dst->ijk_to_lps, L->m);
  /* images by file, so that each file is decoded once */
  int *order = malloc((size_t)nim * sizeof *order);
  if (!order) return tp_fail(err, errlen, TP_ENOMEM, "out of memory");
  int *cnt = calloc((size_t)nfiles + 1, sizeof *cnt);
  if (!cnt) { free(order); return tp_fail(err, errlen, TP_ENOMEM, "out of memory"); }
  for (int i = 0; i < nim; i++) cnt[im[i].file + 1]++;
  for (int f = 0; f < nfiles; f++) cnt[f + 1] += cnt[f];
  for (int i = 0; i < nim; i++) order[cnt[im[i].file]++] = i;
  free(cnt);
  int *grp = malloc((size_t)(nfiles + 1) * sizeof *grp), ng = 0;
  if (!grp) { free(order); return tp_fail(err, errlen, TP_ENOMEM, "out of memory"); }
  for (int q = 0; q < nim; q++)
    if (q == 0 || im[order[q]].file != im[order[q - 1]].file) grp[ng++] = q;
  grp[ng] = nim;
  struct dec_ctx dc = {files, L->im, order, grp, L->nt, L->ns, L->rows, L->cols, L->grid, dst->data, 0};
  rc = pfor_run(ng, L->threads, decode_group, &dc, err, errlen);
  L->rep->monochrome1_inverted = dc.inverted;
  free(grp);
  for (int i = 0; i < nfiles; i++) { dcm_close(files[i].dh); files[i].dh = NULL; } /* done with the files */
  free(order);
  return rc;
}

/* 8. non-uniform steps: linear resampling of src along the normal to the uniform step, into out */
static int resample_slices(struct load *L, const struct volume *src, struct volume *out)
{
  const struct image *im = L->im;
  int ns = L->ns, nt = L->nt, rc;
  int nk = L->rep->nslices, d4[4] = {L->cols, L->rows, nk, nt};
  size_t plane = (size_t)L->rows * (size_t)L->cols;
  if ((rc = vol_alloc(out, d4))) return tp_fail(L->err, L->errlen, rc, "out of memory");
  vol_mat_copy(out->ijk_to_lps, L->m);
  double z0 = im[0].z, dz = (im[ns - 1].z - z0) / (nk - 1);
  int lo = 0;
  for (int k = 0; k < nk; k++) {
    double z = z0 + k * dz;
    while (lo + 2 < ns && im[lo + 1].z <= z) lo++;
    double w = (z - im[lo].z) / (im[lo + 1].z - im[lo].z);
    /* a sample that falls on an acquired slice (within the position tolerance) is that slice */
    if (w < 0 || fabs(z - im[lo].z) < SAME_POS_MM) w = 0;
    if (w > 1 || fabs(z - im[lo + 1].z) < SAME_POS_MM) w = 1;
    for (int t = 0; t < nt; t++) {
      const float *s0 = src->data + plane * ((size_t)lo + (size_t)ns * t), *s1 = s0 + plane;
      float *o = out->data + plane * ((size_t)k + (size_t)nk * t);
      for (size_t p = 0; p < plane; p++) o[p] = (float)((1 - w) * s0[p] + w * s1[p]);
    }
  }
  L->rep->resampled = 1;
  return 0;
}

/* a series that cannot stream: loaded whole, handed over plane by plane, then freed */
static int hand_over(struct load *L, struct volume *out)
{
  const struct series_sink *sk = L->opts->sink;
  size_t plane = (size_t)out->dim[0] * (size_t)out->dim[1];
  int np = out->dim[2] * out->dim[3];
  int rc = sk->begin(sk->ctx, out->dim, out->ijk_to_lps, L->err, L->errlen);
  for (int p = 0; p < np && !rc; p++) rc = sk->plane(sk->ctx, p, out->data + plane * (size_t)p, L->err, L->errlen);
  vol_free(out);
  return rc;
}

int series_load(const char *const *inputs, int ninputs, const struct series_opts *opts, struct volume *out,
                struct series_report *rep, char *err, size_t errlen)
{
  struct series_opts dflt;
  struct series_report local_rep;
  struct volume tmp = {0};
  int rc = 0;
  if (!opts) {
    series_opts_default(&dflt);
    opts = &dflt;
  }
  if (!rep) rep = &local_rep;
  memset(rep, 0, sizeof *rep);
  memset(out, 0, sizeof *out);
  if (!inputs || ninputs < 1) return tp_fail(err, errlen, TP_EINVAL, "no input given");
  struct load L = {.opts = opts, .rep = rep, .err = err, .errlen = errlen,
                   .threads = opts->threads > 0 ? opts->threads : tpool_idle_threads()};
  if ((rc = gather_inputs(&L, inputs, ninputs)) || (rc = read_headers(&L, inputs, ninputs)) || (rc = pick_series(&L)) ||
      (rc = check_series(&L)) ||
      (rc = list_images(&L)) || (rc = split_stacks(&L)) || (rc = slice_geometry(&L)))
    goto fail;
  if (opts->sink && !L.resample && L.per_file == 1) {
    if ((rc = decode_streaming(&L))) goto fail;
    goto done;
  }
  if ((rc = decode_volume(&L, L.resample ? &tmp : out))) goto fail;
  if (L.resample) {
    if ((rc = resample_slices(&L, &tmp, out))) goto fail;
    vol_free(&tmp);
  }
  if (opts->sink && (rc = hand_over(&L, out))) goto fail;
  goto done;
fail:
  vol_free(out);
  vol_free(&tmp);
done:
  load_free(&L);
  return rc;
}

int series_load_volume(const char *const *inputs, int ninputs, struct volume *out, char *err, size_t errlen)
{
  return series_load(inputs, ninputs, NULL, out, NULL, err, errlen);
}
