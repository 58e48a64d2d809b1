/* cmd_volume: `tetrapacs-worker volume INPUT... -o OUT.nii.gz [options]`. Parses the arguments
 * into pipe_volume's options (pipe.h: loads the series, applies the chosen preprocessing stages in
 * the source paper's order, writes the NIfTI) and, on request, writes a JSON report (cJSON).
 *
 * Without preprocessing options and report, the volume is streamed (pipe_volume's stream): planes
 * go to the NIfTI writer as they are decoded, so peak memory is a few planes, not the volume. */
#include <cjson/cJSON.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cmd.h"
#include "dcm.h"
#include "nii.h"
#include "pipe.h"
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

static int write_report(const char *path, const struct pipe_volume_report *vr, const struct prep_opts *p,
                        const char *out_path, char *err, size_t errlen)
{
  const struct series_report *r = &vr->series;
  const struct prep_log *pl = &vr->prep;
  int dtype = vr->dtype;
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
    cJSON_AddBoolToObject(o, "loaded", i == 0 || vr->dim[3] > 1);
    cJSON_AddItemToArray(st, o);
  }
  cJSON_AddNumberToObject(root, "stack_count", r->nstacks);
  cJSON *g = cJSON_AddObjectToObject(root, "geometry");
  cJSON *d = cJSON_AddArrayToObject(g, "dim");
  for (int a = 0; a < 4; a++) cJSON_AddItemToArray(d, cJSON_CreateNumber(vr->dim[a]));
  cJSON *m = cJSON_AddArrayToObject(g, "ijk_to_lps");
  for (int a = 0; a < 4; a++) {
    cJSON *row = cJSON_CreateArray();
    for (int b = 0; b < 4; b++) cJSON_AddItemToArray(row, cJSON_CreateNumber(vr->ijk_to_lps[a][b]));
    cJSON_AddItemToArray(m, row);
  }
  double sp[3];
  vol_spacing(vr->ijk_to_lps, sp);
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
  if (rc) return tp_fail(err, errlen, rc, "%s: cannot write report", path);
  return 0;
}

int cmd_volume(int argc, char **argv)
{
  const char **inputs = calloc((size_t)argc + 1, sizeof *inputs);
  int ninputs = 0, rc = 0, no_stream = 0;
  const char *report = NULL;
  struct pipe_volume_opts vo;
  struct pipe_volume_report rep;
  char err[1024] = "";
  if (!inputs) return tp_err_exit(TP_ENOMEM);
  pipe_volume_opts_default(&vo);
  struct series_opts *so = &vo.series;
  struct prep_opts *po = &vo.prep;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    const char *val = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "-h") || !strcmp(a, "--help")) { usage(stdout); free(inputs); return 0; }
    else if (!strcmp(a, "-o") && val) { vo.out_path = val; i++; }
    else if (!strcmp(a, "--report") && val) { report = val; i++; }
    else if (!strcmp(a, "--all-stacks")) so->all_stacks = 1;
    else if (!strcmp(a, "--no-stream")) no_stream = 1;
    else if (!strcmp(a, "--equalize")) po->equalize = 1;
    else if (!strcmp(a, "--window") && val) {
      i++;
      po->window = 1;
      if (!strcmp(val, "dicom")) vo.dicom_window = 1;
      else {
        const char *comma = strchr(val, ',');
        char lv[64];
        if (!comma || (size_t)(comma - val) >= sizeof lv) goto bad_arg;
        memcpy(lv, val, (size_t)(comma - val));
        lv[comma - val] = 0;
        if (parse_double(lv, &po->level) || parse_double(comma + 1, &po->width) || !(po->width > 0)) goto bad_arg;
      }
    } else if (!strcmp(a, "--spacing") && val) {
      i++;
      so->resample_spacing = 1;
      if (!strcmp(val, "iso")) po->spacing = -1;
      else if (parse_double(val, &po->spacing) || !(po->spacing > 0)) goto bad_arg;
    } else if (!strcmp(a, "--zmedian") && val) {
      double n;
      i++;
      if (parse_double(val, &n) || n != (int)n || n < 0 || n > 99 || ((int)n && !((int)n & 1))) goto bad_arg;
      po->zmedian = (int)n ? (int)n : 5;
    } else if (!strcmp(a, "--mean") && val) {
      i++;
      if (!strcmp(val, "3")) po->mean = 3;
      else if (!strcmp(val, "5")) po->mean = 5;
      else goto bad_arg;
    } else if (a[0] == '-' && a[1]) {
      fprintf(stderr, "tetrapacs-worker volume: unknown or incomplete option '%s'\n", a);
      usage(stderr);
      free(inputs);
      return tp_err_exit(TP_EINVAL);
    } else inputs[ninputs++] = a;
  }
  if (!vo.out_path || ninputs == 0) {
    fprintf(stderr, "tetrapacs-worker volume: %s\n", !vo.out_path ? "-o OUT is required" : "no INPUT given");
    usage(stderr);
    free(inputs);
    return tp_err_exit(TP_EINVAL);
  }
  po->snr = report != NULL;
  vo.inputs = (const char *const *)inputs;
  vo.ninputs = ninputs;
  vo.stream = !no_stream && !report;
  rc = pipe_volume(&vo, NULL, &rep, err, sizeof err);
  if (rc) goto fail;
  if (report && (rc = write_report(report, &rep, &rep.prep_used, vo.out_path, err, sizeof err))) goto fail;
  free(inputs);
  return 0;
bad_arg:
  fprintf(stderr, "tetrapacs-worker volume: bad option value near '%s'\n", argv[argc - 1]);
  usage(stderr);
  free(inputs);
  return tp_err_exit(TP_EINVAL);
fail:
  fprintf(stderr, "tetrapacs-worker volume: %s: %s\n", tp_errname(rc), err[0] ? err : tp_strerror(rc));
  free(inputs);
  return tp_err_exit(rc);
}
