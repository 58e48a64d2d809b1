/* cmd_segment: `tetrapacs-worker segment INPUT -o MASK.nii.gz --profile P [...]` and
 * `tetrapacs-worker aom A B [--labels ...]`. Parses the arguments into pipe_segment's options
 * (pipe.h: loads the input, a DICOM series or a NIfTI, runs the profile, writes the mask in the
 * input's original grid and geometry; `run` calls the same function) and prints one JSON result
 * line (and --report FILE). */
#include <cjson/cJSON.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "aom.h"
#include "cmd.h"
#include "nii.h"
#include "pipe.h"
#include "seg.h"
#include "tp_err.h"

static void usage(FILE *f)
{
  fprintf(f,
          "usage: tetrapacs-worker segment INPUT -o MASK.nii[.gz] --profile P [options]\n"
          "  INPUT              a DICOM series directory (or files of one series), or a NIfTI file\n"
          "  --profile P        mr-brain (1 CSF 2 GM 3 WM) | ct-bone | ct-organ | generic\n"
          "  --seed-mm x,y,z    seed in patient LPS mm (ct-organ, method region)\n"
          "  --method M         lbf | lbf-const | kmeans | fcm | kfcm | region | otsu | kapur\n"
          "  --report FILE      JSON report (iterations, convergence, seconds, label counts)\n"
          "  LBF parameters: --sigma MM --lambda L --nu NU --mu MU --tau0 T --eps E --max-iter N\n"
          "                  --conv-tol F --conv-window K --fit-prior W --fit-shrink S --no-coarse --threads N\n"
          "  ct-bone: --bone-hu HU --band-mm MM --min-component-mm3 V\n"
          "  ct-organ region growing: --rg-k K --rg-tol HU --rg-radius-mm MM --open-layers N\n");
}

static void usage_aom(FILE *f)
{
  fprintf(f,
          "usage: tetrapacs-worker aom A B [--labels 1,2,3]\n"
          "  prints AOM = 2|A n B| / (|A| + |B|) (eq. 26) per label, B mapped onto A's grid\n"
          "  through both geometries (nearest neighbour)\n");
}

static int parse_double(const char *s, double *out)
{
  char *end;
  errno = 0;
  double v = strtod(s, &end);
  if (end == s || *end || errno) return TP_EINVAL;
  *out = v;
  return 0;
}

static int parse_int(const char *s, int *out)
{
  char *end;
  errno = 0;
  long v = strtol(s, &end, 10);
  if (end == s || *end || errno || v < -1000000000L || v > 1000000000L) return TP_EINVAL;
  *out = (int)v;
  return 0;
}

static cJSON *report_json(const struct seg_report *r, const char *out_path, int rc, const char *err)
{
  cJSON *o = cJSON_CreateObject();
  if (!o) return NULL;
  cJSON_AddStringToObject(o, "command", "segment");
  cJSON_AddBoolToObject(o, "ok", rc == 0);
  if (rc) {
    cJSON_AddStringToObject(o, "error", tp_errname(rc));
    cJSON_AddStringToObject(o, "message", err);
    return o;
  }
  cJSON_AddStringToObject(o, "output", out_path);
  pipe_seg_json(o, r);
  return o;
}

int cmd_segment(int argc, char **argv)
{
  struct pipe_segment_opts po;
  pipe_segment_opts_default(&po);
  struct seg_opts o = po.seg;
  const char *inputs[64];
  int nin = 0, have_profile = 0;
  const char *out_path = NULL, *report = NULL;
  char err[512] = "";
  int rc = 0;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    const char *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "-h") || !strcmp(a, "--help")) { usage(stdout); return 0; }
#define NEED() do { if (!v) { fprintf(stderr, "segment: %s needs a value\n", a); return tp_err_exit(TP_EINVAL); } i++; } while (0)
#define DBL(field) do { NEED(); if (parse_double(v, &(field))) goto badval; } while (0)
    if (!strcmp(a, "-o")) { NEED(); out_path = v; }
    else if (!strcmp(a, "--report")) { NEED(); report = v; }
    else if (!strcmp(a, "--profile")) {
      NEED();
      if (seg_parse_profile(v, &o.profile)) {
        fprintf(stderr, "segment: unknown profile '%s' (mr-brain, ct-bone, ct-organ, generic)\n", v);
        return tp_err_exit(TP_EPROFILE);
      }
      have_profile = 1;
    } else if (!strcmp(a, "--method")) {
      NEED();
      if (seg_parse_method(v, &o.method)) {
        fprintf(stderr, "segment: unknown method '%s'\n", v);
        return tp_err_exit(TP_EPROFILE);
      }
    } else if (!strcmp(a, "--seed-mm")) {
      NEED();
      char *e1, *e2, *e3;
      o.seed_lps[0] = strtod(v, &e1);
      if (*e1 != ',') goto badval;
      o.seed_lps[1] = strtod(e1 + 1, &e2);
      if (*e2 != ',') goto badval;
      o.seed_lps[2] = strtod(e2 + 1, &e3);
      if (*e3 || e3 == e2 + 1) goto badval;
      o.has_seed = 1;
    }
    else if (!strcmp(a, "--sigma")) DBL(o.lbf.sigma_mm);
    else if (!strcmp(a, "--lambda")) { DBL(o.lbf.lambda1); o.lbf.lambda2 = o.lbf.lambda1; }
    else if (!strcmp(a, "--nu")) DBL(o.lbf.nu);
    else if (!strcmp(a, "--mu")) DBL(o.lbf.mu);
    else if (!strcmp(a, "--tau0")) DBL(o.lbf.tau0);
    else if (!strcmp(a, "--eps")) DBL(o.lbf.eps);
    else if (!strcmp(a, "--conv-tol")) DBL(o.lbf.conv_tol);
    else if (!strcmp(a, "--fit-prior")) DBL(o.lbf.fit_prior);
    else if (!strcmp(a, "--fit-shrink")) DBL(o.lbf.fit_shrink);
    else if (!strcmp(a, "--bone-hu")) DBL(o.bone_hu);
    else if (!strcmp(a, "--rg-k")) DBL(o.rg_k);
    else if (!strcmp(a, "--rg-tol")) DBL(o.rg_tol);
    else if (!strcmp(a, "--rg-radius-mm")) DBL(o.rg_radius_mm);
    else if (!strcmp(a, "--open-layers")) { NEED(); if (parse_int(v, &o.open_layers) || o.open_layers < 0) goto badval; }
    else if (!strcmp(a, "--band-mm")) DBL(o.band_mm);
    else if (!strcmp(a, "--min-component-mm3")) DBL(o.min_component_mm3);
    else if (!strcmp(a, "--max-iter")) { NEED(); if (parse_int(v, &o.lbf.max_iter) || o.lbf.max_iter < 0) goto badval; }
    else if (!strcmp(a, "--conv-window")) { NEED(); if (parse_int(v, &o.lbf.conv_window) || o.lbf.conv_window < 1) goto badval; }
    else if (!strcmp(a, "--threads")) { NEED(); if (parse_int(v, &o.lbf.nthreads)) goto badval; }
    else if (!strcmp(a, "--no-coarse")) o.lbf.coarse_fit = 0;
    else if (a[0] == '-' && a[1]) { fprintf(stderr, "segment: unknown option '%s'\n", a); usage(stderr); return tp_err_exit(TP_EINVAL); }
    else if (nin < 64) inputs[nin++] = a;
    else { fprintf(stderr, "segment: too many inputs\n"); return tp_err_exit(TP_EINVAL); }
    continue;
  badval:
    fprintf(stderr, "segment: bad value '%s' for %s\n", v, a);
    return tp_err_exit(TP_EINVAL);
#undef NEED
#undef DBL
  }
  if (!nin || !out_path || !have_profile) {
    fprintf(stderr, "segment: INPUT, -o and --profile are required\n");
    usage(stderr);
    return tp_err_exit(TP_EINVAL);
  }
  struct pipe_segment_report rep;
  po.inputs = inputs;
  po.ninputs = nin;
  po.seg = o;
  po.out_path = out_path;
  if (o.lbf.nthreads > 0) po.threads = o.lbf.nthreads; /* the decoding too */
  rc = pipe_segment(&po, NULL, &rep, err, sizeof err);
  cJSON *j = report_json(&rep.seg, out_path, rc, err);
  char *txt = cJSON_PrintUnformatted(j);
  if (txt) printf("%s\n", txt);
  if (report && txt) {
    FILE *f = fopen(report, "w");
    if (!f || fputs(txt, f) < 0 || fputc('\n', f) < 0) {
      fprintf(stderr, "segment: cannot write report %s\n", report);
      if (!rc) rc = TP_EIO;
    }
    if (f && fclose(f) && !rc) rc = TP_EIO;
  }
  free(txt);
  cJSON_Delete(j);
  if (rc) fprintf(stderr, "segment: %s: %s\n", tp_strerror(rc), err[0] ? err : tp_strerror(rc));
  return tp_err_exit(rc);
}

int cmd_aom(int argc, char **argv)
{
  const char *pa = NULL, *pb = NULL;
  int labels[256], nl = 0;
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "-h") || !strcmp(argv[i], "--help")) { usage_aom(stdout); return 0; }
    if (!strcmp(argv[i], "--labels") && i + 1 < argc) {
      const char *s = argv[++i];
      while (*s) {
        char *e;
        long l = strtol(s, &e, 10);
        if (e == s || l < 1 || l > 255 || nl >= 256 || (*e && *e != ',')) {
          fprintf(stderr, "aom: bad --labels '%s'\n", argv[i]);
          return tp_err_exit(TP_EINVAL);
        }
        labels[nl++] = (int)l;
        s = *e ? e + 1 : e;
      }
    } else if (argv[i][0] == '-') {
      fprintf(stderr, "aom: unknown option '%s'\n", argv[i]);
      return tp_err_exit(TP_EINVAL);
    } else if (!pa) pa = argv[i];
    else if (!pb) pb = argv[i];
    else { fprintf(stderr, "aom: two label images expected\n"); return tp_err_exit(TP_EINVAL); }
  }
  if (!pa || !pb) {
    usage_aom(stderr);
    return tp_err_exit(TP_EINVAL);
  }
  struct mask a = {0}, b = {0};
  char err[512] = "";
  int rc = nii_read_mask(pa, &a, err, sizeof err);
  if (!rc) rc = nii_read_mask(pb, &b, err, sizeof err);
  if (!rc && !nl) { /* every label present in either */
    uint8_t seen[256] = {0};
    for (size_t v = 0; v < vol_nvox3(a.dim); v++) seen[a.data[v]] = 1;
    for (size_t v = 0; v < vol_nvox3(b.dim); v++) seen[b.data[v]] = 1;
    for (int l = 1; l < 256; l++)
      if (seen[l]) labels[nl++] = l;
  }
  struct aom_result res[256];
  if (!rc) rc = aom_compute(&a, &b, labels, nl, res);
  if (!rc)
    for (int i = 0; i < nl; i++)
      printf("label=%d aom=%.6f a=%zu b=%zu ab=%zu\n", res[i].label, res[i].aom, res[i].na, res[i].nb,
             res[i].nab);
  if (rc) fprintf(stderr, "aom: %s: %s\n", tp_strerror(rc), err[0] ? err : tp_strerror(rc));
  mask_free(&a);
  mask_free(&b);
  return tp_err_exit(rc);
}
