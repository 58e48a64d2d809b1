/* cmd_volume: `tetrapacs-worker volume INPUT... -o OUT.nii.gz [options]`. Parses the arguments
 * into pipe_volume's options (pipe.h: loads the series, applies the chosen preprocessing stages in
 * the source paper's order, writes the NIfTI) and, on request, writes a JSON report (cJSON).
 *
 * Without preprocessing options and report, the volume is streamed (pipe_volume's stream): planes
 * go to the NIfTI writer as they are decoded, so peak memory is a few planes, not the volume. */
#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "cmd.h"
#include "dcm.h"
#include "nii.h"
#include "pipe.h"
#include "prep.h"
#include "series.h"
#include "tp_err.h"

enum { V_OUT = 256, V_WINDOW, V_SPACING, V_ZMEDIAN, V_MEAN, V_EQUALIZE, V_ALL_STACKS, V_REPORT, V_NO_STREAM,
       V_SERIES, V_PHILIPS };

static const struct cli_opt vol_opts_table[] = {
  {V_OUT, "output", 'o', "OUT.nii[.gz]", "output NIfTI-1 (.nii, or .nii.gz compressed)", 1},
  {V_SERIES, "series", 0, "UID", "the series to load when the inputs hold several (their list is\n"
                                 "printed when no UID is given)", 0},
  {V_PHILIPS, "philips-scaling", 0, "precise|display", "Philips series with a private ScaleSlope: the scanner's\n"
                                      "floating-point values as dcm2niix writes them (precise, the\n"
                                      "default) or the displayed values (the DICOM Rescale only)", 0},
  {V_WINDOW, "window", 0, "L,W|dicom", "grey transform of eq. 2 (0 at or below L-W/2, 255 above L+W/2);\n"
                                       "dicom takes the file's WindowCenter/Width", 0},
  {V_SPACING, "spacing", 0, "iso|MM", "trilinear resampling between slices (eq. 15) to the in-plane\n"
                                      "spacing (iso) or to MM; also allows non-uniform slice steps", 0},
  {V_ZMEDIAN, "zmedian", 0, "N", "1-D median along z, length N (odd; 0 means 5)", 0},
  {V_MEAN, "mean", 0, "3|5", "weighted in-plane neighbourhood mean (eq. 16)", 0},
  {V_EQUALIZE, "equalize", 0, NULL, "histogram equalization (to 0..255)", 0},
  {V_ALL_STACKS, "all-stacks", 0, NULL, "every stack (echo, phase, time point) as a 4-D volume", 0},
  {V_REPORT, "report", 0, "FILE", "also write the result, with the SNR (eq. 25) before/after, to FILE", 0},
  {V_NO_STREAM, "no-stream", 0, NULL, "hold the whole volume in memory even without preprocessing\n"
                                      "(the output is the same bytes; for tests and comparisons)", 0},
  {0, NULL, 0, NULL, NULL, 0},
};

static const struct cli_cmd vol_cmd = {
  "volume", "INPUT...",
  "  INPUT                     a directory (searched recursively) or DICOM files of one series\n",
  vol_opts_table,
  "Without options the values are the stored values rescaled to physical units (HU for CT),\n"
  "written as int16 when integral and in range, else float32. Prints one JSON object on stdout\n"
  "(series, stacks, geometry, preprocessing).\n", 0,
};

static const char *const vol_stages[] = {"volume"};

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

/* The command's result object (NULL: out of memory); the SNR figures only when computed. */
static cJSON *result_json(const struct pipe_volume_report *vr, const struct prep_opts *p, const char *out_path)
{
  const struct series_report *r = &vr->series;
  const struct prep_log *pl = &vr->prep;
  int dtype = vr->dtype;
  cJSON *root = cJSON_CreateObject();
  if (!root) return NULL;
  cJSON_AddStringToObject(root, "command", "volume");
  cJSON_AddBoolToObject(root, "ok", 1);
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
  cJSON_AddStringToObject(s, "scaling", r->scaling ? r->scaling : "none");
  if (r->philips_scale_slope > 0) cJSON_AddNumberToObject(s, "philips_scale_slope", r->philips_scale_slope);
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
  if (p->snr) {
    cJSON_AddNumberToObject(pp, "snr_before_db", pl->snr_before);
    cJSON_AddNumberToObject(pp, "snr_after_db", pl->snr_after);
    cJSON_AddStringToObject(pp, "snr_definition", PREP_SNR_DEFINITION);
  }
  cJSON_AddNumberToObject(root, "seconds", vr->seconds);
  cJSON_AddBoolToObject(root, "streamed", vr->streamed);
  return root;
}

static int write_report(const char *path, const cJSON *root, char *err, size_t errlen)
{
  char *txt = cJSON_Print(root);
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
  int rc = 0, no_stream = 0, id;
  const char *report = NULL, *series_uid = NULL;
  struct pipe_volume_opts vo;
  struct pipe_volume_report rep;
  char err[4096] = "";
  double n;
  struct cli c;
  pipe_volume_opts_default(&vo);
  struct series_opts *so = &vo.series;
  struct prep_opts *po = &vo.prep;
  cli_init(&c, &vol_cmd, argc, argv);
  while ((id = cli_next(&c)) > 0) {
    const char *val = c.val;
    switch (id) {
    case V_OUT: vo.out_path = val; break;
    case V_REPORT: report = val; break;
    case V_SERIES: series_uid = val; break;
    case V_ALL_STACKS: so->all_stacks = 1; break;
    case V_PHILIPS:
      if (strcmp(val, "precise") && strcmp(val, "display")) return cli_bad_value(&c, "precise or display");
      so->philips_display = !strcmp(val, "display");
      break;
    case V_NO_STREAM: no_stream = 1; break;
    case V_EQUALIZE: po->equalize = 1; break;
    case V_WINDOW: {
      po->window = 1;
      if (!strcmp(val, "dicom")) {
        vo.dicom_window = 1;
        break;
      }
      const char *comma = strchr(val, ',');
      char lv[64];
      if (!comma || (size_t)(comma - val) >= sizeof lv) return cli_bad_value(&c, "L,W or dicom");
      memcpy(lv, val, (size_t)(comma - val));
      lv[comma - val] = 0;
      if (cli_num(lv, -HUGE_VAL, HUGE_VAL, &po->level) || cli_num(comma + 1, 1e-300, HUGE_VAL, &po->width))
        return cli_bad_value(&c, "L,W (W > 0) or dicom");
      break;
    }
    case V_SPACING:
      so->resample_spacing = 1;
      if (!strcmp(val, "iso")) po->spacing = -1;
      else if (cli_num(val, 1e-300, HUGE_VAL, &po->spacing)) return cli_bad_value(&c, "iso or a spacing in mm > 0");
      break;
    case V_ZMEDIAN:
      if (cli_num(val, 0, 99, &n) || n != (int)n || ((int)n && !((int)n & 1)))
        return cli_bad_value(&c, "an odd length up to 99, or 0");
      po->zmedian = (int)n ? (int)n : 5;
      break;
    case V_MEAN:
      if (!strcmp(val, "3")) po->mean = 3;
      else if (!strcmp(val, "5")) po->mean = 5;
      else return cli_bad_value(&c, "3 or 5");
      break;
    default: break;
    }
  }
  if (id == CLI_EXIT) return c.status;
  if (!c.nops) return cli_usage_error(&c, "no INPUT given");
  if (!vo.out_path) return cli_usage_error(&c, "-o OUT.nii[.gz] is required");
  if (!cli_is_nifti_name(vo.out_path))
    return cli_usage_error(&c, "-o %s: the volume is a NIfTI file, named .nii or .nii.gz", vo.out_path);
  po->snr = report != NULL;
  vo.inputs = (const char *const *)c.ops;
  vo.ninputs = c.nops;
  cJSON *j = NULL;
  vo.series.series_uid = series_uid;
  vo.stream = !no_stream && !report;
  struct cli_progress pr;
  cli_progress_init(&pr, &c, vol_stages, 1);
  vo.progress = (struct pipe_progress){cli_progress_fn, &pr};
  rc = pipe_volume(&vo, NULL, &rep, err, sizeof err);
  if (rc) goto fail;
  if (!(j = result_json(&rep, &rep.prep_used, vo.out_path))) {
    rc = tp_fail(err, sizeof err, TP_ENOMEM, "out of memory");
    goto fail;
  }
  if (report && (rc = write_report(report, j, err, sizeof err))) goto fail;
  return tp_err_exit(cmd_print_json("volume", j));
fail:
  cJSON_Delete(j);
  fprintf(stderr, "tetrapacs-worker volume: %s: %s\n", tp_errname(rc), err[0] ? err : tp_strerror(rc));
  return tp_err_exit(rc);
}
