/* cmd_volume: `tetrapacs-worker volume INPUT... -o OUT.nii.gz [options]`. Parses the arguments,
 * loads the series (series.c), applies the chosen preprocessing stages in the source paper's
 * order (prep.c), writes the NIfTI (nii.c) and, on request, a JSON report (cJSON).
 *
 * Without preprocessing options and report, the volume is streamed: series.c hands over decoded
 * planes in order and nii.c writes each at once, so peak memory is a few planes, not the volume.
 * The datatype rule is the whole-volume one (int16 when every value is an integer in range, else
 * float32): the stream is written as int16 until a plane does not fit, and then started again as
 * float32 (every plane of such a series is fractional in practice, so the first one tells). */
#include <cjson/cJSON.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cmd.h"
#include "dcm.h"
#include "nii.h"
#include "prep.h"
#include "series.h"
#include "tp_err.h"

static void usage(FILE *f)
{
  fprintf(f,
          "usage: tetrapacs-worker volume INPUT... -o OUT.nii[.gz] [options]\n"
          "  INPUT            a directory (searched recursively) or DICOM files of one series\n"
          "  -o OUT           output NIfTI-1; .gz compresses\n"
          "  --window L,W     grey transform of eq. 2 (0 at or below L-W/2, 255 above L+W/2);\n"
          "                   --window dicom takes the file's WindowCenter/Width\n"
          "  --spacing iso|MM trilinear resampling between slices (eq. 15) to the in-plane spacing\n"
          "                   (iso) or to MM; also allows non-uniform slice steps (resampled)\n"
          "  --zmedian N      1-D median along z, length N (odd; 5 if N omitted as 0)\n"
          "  --mean 3|5       weighted in-plane neighbourhood mean (eq. 16)\n"
          "  --equalize       histogram equalization (to 0..255)\n"
          "  --all-stacks     every stack (echo, phase, time point) as a 4-D volume\n"
          "  --report FILE    JSON report: series, stacks, spacing, tilt, SNR (eq. 25) before/after\n"
          "  --no-stream      hold the whole volume in memory even without the options above\n"
          "                   (the output is the same bytes; for tests and comparisons)\n"
          "Without options the values are the stored values rescaled to physical units (HU for CT),\n"
          "written as int16 when integral and in range, else float32.\n");
}

static int parse_double(const char *s, double *out)
{
  char *end;
  double v = strtod(s, &end);
  if (end == s || *end) return TP_EINVAL;
  *out = v;
  return 0;
}

static const char *int_or_null(int v, char *buf, size_t n)
{
  if (v == DCM_NONE) return NULL;
  snprintf(buf, n, "%d", v);
  return buf;
}

static void add_int_or_null(cJSON *o, const char *k, int v)
{
  char b[16];
  if (int_or_null(v, b, sizeof b)) cJSON_AddNumberToObject(o, k, v);
  else cJSON_AddNullToObject(o, k);
}

static int write_report(const char *path, const struct series_report *r, const struct volume *v,
                        const struct prep_opts *p, const struct prep_log *pl, const char *out_path, int dtype,
                        char *err, size_t errlen)
{
  cJSON *root = cJSON_CreateObject();
  if (!root) return TP_ENOMEM;
  cJSON_AddStringToObject(root, "output", out_path);
  cJSON_AddStringToObject(root, "datatype", dtype == NII_INT16 ? "int16" : "float32");
  cJSON *s = cJSON_AddObjectToObject(root, "series");
  cJSON_AddStringToObject(s, "series_uid", r->series_uid);
  cJSON_AddStringToObject(s, "modality", r->modality);
  cJSON_AddStringToObject(s, "transfer_syntax", r->tsuid);
  cJSON_AddStringToObject(s, "photometric", r->photometric);
  cJSON_AddNumberToObject(s, "files", r->nfiles);
  cJSON_AddNumberToObject(s, "skipped_non_dicom", r->nskipped);
  cJSON_AddNumberToObject(s, "duplicate_instances_dropped", r->nduplicates);
  cJSON_AddNumberToObject(s, "images", r->nimages);
  cJSON_AddNumberToObject(s, "mosaic_slices", r->mosaic);
  cJSON_AddNumberToObject(s, "multiframe_frames", r->multiframe);
  cJSON_AddBoolToObject(s, "rescaled", r->rescaled);
  cJSON_AddNumberToObject(s, "rescale_slope", r->slope);
  cJSON_AddNumberToObject(s, "rescale_intercept", r->intercept);
  cJSON_AddBoolToObject(s, "monochrome1_inverted", r->monochrome1_inverted);
  cJSON_AddBoolToObject(s, "instance_order_differs_from_position", r->reordered);
  if (r->has_window) {
    cJSON_AddNumberToObject(s, "window_center", r->window_center);
    cJSON_AddNumberToObject(s, "window_width", r->window_width);
  }
  cJSON *st = cJSON_AddArrayToObject(root, "stacks");
  for (int i = 0; i < r->nstacks && i < SERIES_MAX_STACKS; i++) {
    cJSON *o = cJSON_CreateObject();
    add_int_or_null(o, "echo", r->stacks[i].echo);
    add_int_or_null(o, "temporal_position", r->stacks[i].temporal);
    add_int_or_null(o, "acquisition", r->stacks[i].acquisition);
    cJSON_AddStringToObject(o, "image_type", r->stacks[i].image_type);
    cJSON_AddNumberToObject(o, "slices", r->stacks[i].nslices);
    cJSON_AddBoolToObject(o, "loaded", i == 0 || v->dim[3] > 1);
    cJSON_AddItemToArray(st, o);
  }
  cJSON_AddNumberToObject(root, "stack_count", r->nstacks);
  cJSON *g = cJSON_AddObjectToObject(root, "geometry");
  cJSON *d = cJSON_AddArrayToObject(g, "dim");
  for (int a = 0; a < 4; a++) cJSON_AddItemToArray(d, cJSON_CreateNumber(v->dim[a]));
  cJSON *m = cJSON_AddArrayToObject(g, "ijk_to_lps");
  for (int a = 0; a < 4; a++) {
    cJSON *row = cJSON_CreateArray();
    for (int b = 0; b < 4; b++) cJSON_AddItemToArray(row, cJSON_CreateNumber(v->ijk_to_lps[a][b]));
    cJSON_AddItemToArray(m, row);
  }
  double sp[3];
  vol_spacing(v->ijk_to_lps, sp);
  cJSON *spa = cJSON_AddArrayToObject(g, "spacing_mm");
  for (int a = 0; a < 3; a++) cJSON_AddItemToArray(spa, cJSON_CreateNumber(sp[a]));
  cJSON_AddNumberToObject(g, "slice_step_mm", r->step);
  cJSON_AddNumberToObject(g, "slice_step_min_mm", r->step_min);
  cJSON_AddNumberToObject(g, "slice_step_max_mm", r->step_max);
  cJSON_AddBoolToObject(g, "nonuniform_spacing", r->nonuniform);
  cJSON_AddBoolToObject(g, "spacing_resampled", r->resampled);
  cJSON_AddBoolToObject(g, "gantry_tilt", r->tilted);
  cJSON_AddNumberToObject(g, "tilt_degrees", r->tilt_deg);
  cJSON *pp = cJSON_AddObjectToObject(root, "preprocessing");
  if (p->window) {
    cJSON_AddNumberToObject(pp, "window_level", p->level);
    cJSON_AddNumberToObject(pp, "window_width", p->width);
  }
  if (p->spacing != 0) cJSON_AddNumberToObject(pp, "spacing_mm", pl->spacing);
  if (p->zmedian) cJSON_AddNumberToObject(pp, "zmedian", p->zmedian);
  if (p->mean) cJSON_AddNumberToObject(pp, "mean", p->mean);
  cJSON_AddBoolToObject(pp, "equalize", p->equalize);
  cJSON_AddNumberToObject(pp, "snr_before_db", pl->snr_before);
  cJSON_AddNumberToObject(pp, "snr_after_db", pl->snr_after);
  cJSON_AddStringToObject(pp, "snr_definition", PREP_SNR_DEFINITION);
  char *txt = cJSON_Print(root);
  cJSON_Delete(root);
  if (!txt) return TP_ENOMEM;
  FILE *f = fopen(path, "w");
  int rc = 0;
  if (!f || fputs(txt, f) < 0 || fputc('\n', f) < 0) rc = TP_EIO;
  if (f && fclose(f)) rc = TP_EIO;
  free(txt);
  if (rc) snprintf(err, errlen, "%s: cannot write report", path);
  return rc;
}

/* The streaming sink: planes straight into the NIfTI writer. */
struct stream_out {
  const char *path;
  int dtype;
  struct nii_writer *w;
  size_t plane;
  int nofit; /* int16 refused a plane: start again as float32 */
};

static int stream_begin(void *ctx, const int dim[4], const double m[4][4], char *err, size_t errlen)
{
  struct stream_out *s = ctx;
  s->plane = (size_t)dim[0] * (size_t)dim[1];
  return nii_writer_open(s->path, dim, m, s->dtype, &s->w, err, errlen);
}

static int stream_plane(void *ctx, int p, const float *v, char *err, size_t errlen)
{
  struct stream_out *s = ctx;
  (void)p;
  int rc = nii_writer_put(s->w, v, s->plane, err, errlen);
  if (rc == TP_ERANGE && s->dtype == NII_INT16) s->nofit = 1;
  return rc;
}

/* Loads and writes without holding the volume; rep as series_load fills it. */
static int stream_volume(const char *const *inputs, int n, const struct series_opts *so, const char *path,
                         struct series_report *rep, char *err, size_t errlen)
{
  struct series_opts o = *so;
  struct stream_out s = {path, NII_INT16, NULL, 0, 0};
  struct series_sink sink = {stream_begin, stream_plane, &s};
  struct volume none;
  o.sink = &sink;
  int rc = series_load(inputs, n, &o, &none, rep, err, errlen);
  if (rc && s.nofit) {
    nii_writer_abort(s.w);
    s = (struct stream_out){path, NII_FLOAT32, NULL, 0, 0};
    err[0] = 0;
    rc = series_load(inputs, n, &o, &none, rep, err, errlen);
  }
  if (rc) {
    nii_writer_abort(s.w);
    return rc;
  }
  return s.w ? nii_writer_close(s.w, err, errlen) : 0;
}

int cmd_volume(int argc, char **argv)
{
  const char **inputs = calloc((size_t)argc + 1, sizeof *inputs);
  int ninputs = 0, rc = 0, dicom_window = 0, no_stream = 0;
  const char *out_path = NULL, *report = NULL;
  struct series_opts so;
  struct prep_opts po;
  struct series_report rep;
  struct prep_log pl;
  struct volume v = {0};
  char err[1024] = "";
  if (!inputs) return tp_err_exit(TP_ENOMEM);
  series_opts_default(&so);
  prep_opts_default(&po);
  memset(&pl, 0, sizeof pl);
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    const char *val = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "-h") || !strcmp(a, "--help")) { usage(stdout); free(inputs); return 0; }
    else if (!strcmp(a, "-o") && val) { out_path = val; i++; }
    else if (!strcmp(a, "--report") && val) { report = val; i++; }
    else if (!strcmp(a, "--all-stacks")) so.all_stacks = 1;
    else if (!strcmp(a, "--no-stream")) no_stream = 1;
    else if (!strcmp(a, "--equalize")) po.equalize = 1;
    else if (!strcmp(a, "--window") && val) {
      i++;
      po.window = 1;
      if (!strcmp(val, "dicom")) dicom_window = 1;
      else {
        const char *comma = strchr(val, ',');
        char lv[64];
        if (!comma || (size_t)(comma - val) >= sizeof lv) goto bad_arg;
        memcpy(lv, val, (size_t)(comma - val));
        lv[comma - val] = 0;
        if (parse_double(lv, &po.level) || parse_double(comma + 1, &po.width) || !(po.width > 0)) goto bad_arg;
      }
    } else if (!strcmp(a, "--spacing") && val) {
      i++;
      so.resample_spacing = 1;
      if (!strcmp(val, "iso")) po.spacing = -1;
      else if (parse_double(val, &po.spacing) || !(po.spacing > 0)) goto bad_arg;
    } else if (!strcmp(a, "--zmedian") && val) {
      double n;
      i++;
      if (parse_double(val, &n) || n != (int)n || n < 0 || n > 99 || ((int)n && !((int)n & 1))) goto bad_arg;
      po.zmedian = (int)n ? (int)n : 5;
    } else if (!strcmp(a, "--mean") && val) {
      i++;
      if (!strcmp(val, "3")) po.mean = 3;
      else if (!strcmp(val, "5")) po.mean = 5;
      else goto bad_arg;
    } else if (a[0] == '-' && a[1]) {
      fprintf(stderr, "tetrapacs-worker volume: unknown or incomplete option '%s'\n", a);
      usage(stderr);
      free(inputs);
      return tp_err_exit(TP_EINVAL);
    } else inputs[ninputs++] = a;
  }
  if (!out_path || ninputs == 0) {
    fprintf(stderr, "tetrapacs-worker volume: %s\n", !out_path ? "-o OUT is required" : "no INPUT given");
    usage(stderr);
    free(inputs);
    return tp_err_exit(TP_EINVAL);
  }
  po.snr = report != NULL;
  if (!no_stream && !report && !po.window && po.spacing == 0 && !po.zmedian && !po.mean && !po.equalize) {
    rc = stream_volume((const char *const *)inputs, ninputs, &so, out_path, &rep, err, sizeof err);
    if (rc) goto fail;
    free(inputs);
    return 0;
  }
  rc = series_load(inputs, ninputs, &so, &v, &rep, err, sizeof err);
  if (rc) goto fail;
  if (dicom_window) {
    if (!rep.has_window) { rc = TP_EMISSING; snprintf(err, sizeof err, "--window dicom: the series has no WindowCenter/Width"); goto fail; }
    po.level = rep.window_center;
    po.width = rep.window_width;
  }
  rc = prep_run(&v, &po, &pl, err, sizeof err);
  if (rc) goto fail;
  int dtype = nii_fits_int16(&v) ? NII_INT16 : NII_FLOAT32;
  rc = nii_write_volume(out_path, &v, dtype, err, sizeof err);
  if (rc) goto fail;
  if (report && (rc = write_report(report, &rep, &v, &po, &pl, out_path, dtype, err, sizeof err))) goto fail;
  vol_free(&v);
  free(inputs);
  return 0;
bad_arg:
  fprintf(stderr, "tetrapacs-worker volume: bad option value near '%s'\n", argv[argc - 1]);
  usage(stderr);
  free(inputs);
  return tp_err_exit(TP_EINVAL);
fail:
  fprintf(stderr, "tetrapacs-worker volume: %s: %s\n", tp_errname(rc), err[0] ? err : tp_strerror(rc));
  vol_free(&v);
  free(inputs);
  return tp_err_exit(rc);
}
