/* cmd_segment: `tetrapacs-worker segment INPUT -o MASK.nii.gz --profile P [...]` and
 * `tetrapacs-worker aom A B [--labels A:B,...]`. segment parses the arguments (cli.h) into
 * pipe_segment's options (pipe.h: loads the input, a DICOM series or a NIfTI, runs the profile,
 * writes the mask in the input's original grid and geometry; `run` calls the same function) and
 * prints one JSON result line (and --report FILE); aom prints one JSON object of overlaps.
 *
 * Seeds are given in the user's frame and turned into the LPS millimetres the profiles take:
 * --seed-mm is LPS, --seed-ras is RAS (a NIfTI viewer's: x and y negated), --seed-voxel is a
 * voxel of the input grid (its geometry read first: the NIfTI, or the series' headers). A seed
 * outside the volume is reported with whether its RAS mirror would be inside. */
#include <cjson/cJSON.h>
#include <errno.h>
#include <malloc.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "aom.h"
#include "cli.h"
#include "cmd.h"
#include "nii.h"
#include "pipe.h"
#include "seg.h"
#include "series.h"
#include "tp_err.h"

enum {
  O_OUT = 256, O_PROFILE, O_METHOD, O_SEED_MM, O_SEED_RAS, O_SEED_VOXEL, O_REPORT, O_SIGMA, O_LAMBDA,
  O_NU, O_MU, O_TAU0, O_EPS, O_MAX_ITER, O_CONV_TOL, O_CONV_WINDOW, O_FIT_PRIOR, O_FIT_SHRINK,
  O_NO_COARSE, O_THREADS, O_BONE_HU, O_BAND_MM, O_MIN_COMP, O_RG_K, O_RG_TOL, O_RG_RADIUS, O_OPEN, O_SERIES,
  O_RANDOM_SEED
};

static const struct cli_opt seg_opts_table[] = {
  {O_OUT, "output", 'o', "MASK.nii[.gz]", "the uint8 label mask (NIfTI-1; .gz compresses)", 1},
  {O_PROFILE, "profile", 0, "P", "mr-brain (1 CSF 2 GM 3 WM) | ct-bone | ct-organ | generic", 1},
  {O_SERIES, "series", 0, "UID", "the series to segment when the inputs hold several", 0},
  {O_METHOD, "method", 0, "M", "lbf | lbf-const | kmeans | fcm | kfcm | flicm | aco | mrf | otsu | kapur |\n"
                                   "fwe | cheng | region | watershed | graphcut", 0},
  {O_SEED_MM, "seed-mm", 0, "x,y,z", "seed in patient LPS mm (DICOM's frame; ct-organ, --method region, watershed,\n"
                                   "graphcut)", 0},
  {O_SEED_RAS, "seed-ras", 0, "x,y,z", "seed in RAS mm (a NIfTI viewer's frame: LPS with x, y negated)", 0},
  {O_SEED_VOXEL, "seed-voxel", 0, "i,j,k", "seed voxel of the input grid (0-based; DICOM: column, row,\n"
                                        "slice in ascending position)", 0},
  {O_REPORT, "report", 0, "FILE", "also write the JSON result to FILE", 0},
  {O_SIGMA, "sigma", 0, "MM", "LBF: local fitting kernel sigma", 0},
  {O_LAMBDA, "lambda", 0, "L", "LBF: fitting weight (lambda1 = lambda2)", 0},
  {O_NU, "nu", 0, "NU", "LBF: length term weight", 0},
  {O_MU, "mu", 0, "MU", "LBF: distance regularisation weight", 0},
  {O_TAU0, "tau0", 0, "T", "LBF: time step", 0},
  {O_EPS, "eps", 0, "E", "LBF: Heaviside width", 0},
  {O_MAX_ITER, "max-iter", 0, "N", "LBF: iteration cap", 0},
  {O_CONV_TOL, "conv-tol", 0, "F", "LBF: converged at Dice >= 1 - F with the mask K iterations before", 0},
  {O_CONV_WINDOW, "conv-window", 0, "K", "LBF: the window K of --conv-tol (iterations)", 0},
  {O_FIT_PRIOR, "fit-prior", 0, "W", "LBF: fitting prior weight", 0},
  {O_FIT_SHRINK, "fit-shrink", 0, "S", "LBF: fitting shrink", 0},
  {O_NO_COARSE, "no-coarse", 0, NULL, "LBF: no coarse fit first", 0},
  {O_RANDOM_SEED, "random-seed", 0, "N", "aco: seed of the random choices (default 1; same seed, same mask)", 0},
  {O_THREADS, "threads", 0, "N", "threads of the decoding and the LBF (default: idle CPUs)", 0},
  {O_BONE_HU, "bone-hu", 0, "HU", "ct-bone: threshold start (default 200)", 0},
  {O_BAND_MM, "band-mm", 0, "MM", "ct-bone: refinement band half width (default 3)", 0},
  {O_MIN_COMP, "min-component-mm3", 0, "V", "ct-bone: smaller components removed (default 100)", 0},
  {O_RG_K, "rg-k", 0, "K", "ct-organ region growing: k standard deviations", 0},
  {O_RG_TOL, "rg-tol", 0, "HU", "ct-organ region growing: tolerance floor", 0},
  {O_RG_RADIUS, "rg-radius-mm", 0, "MM", "ct-organ region growing: local-mean box half width", 0},
  {O_OPEN, "open-layers", 0, "N", "ct-organ: opening that cuts leaks, voxel layers (default 2)", 0},
  {0, NULL, 0, NULL, NULL, 0},
};

static const struct cli_cmd seg_cmd = {
  "segment", "INPUT...",
  "  INPUT                     a DICOM series directory (or files of one series), or a NIfTI file\n",
  seg_opts_table,
  "The seed options are one of --seed-mm, --seed-ras, --seed-voxel; ct-organ and --method region,\n"
  "watershed and graphcut need one, the other profiles and methods take none. Prints one JSON object on stdout.\n", 0,
};

static const char *const seg_stages[] = {"volume", "segment", "write"};

/* ---- seeds ---- */

struct geom_only {
  int dim[3];
  double m[4][4];
};

static int geom_begin(void *ctx, const int dim[4], const double ijk_to_lps[4][4], char *err, size_t errlen)
{
  struct geom_only *g = ctx;
  memcpy(g->dim, dim, sizeof g->dim);
  vol_mat_copy(g->m, ijk_to_lps);
  (void)err;
  (void)errlen;
  return TP_ECANCELED; /* the geometry is all we want: stop before the pixels */
}

/* The input's grid and geometry without its segmentation: a NIfTI's header (the file read), a
 * series' headers (its pixels not decoded; series_uid as --series picks it, NULL: the one series). */
static int input_geometry(const char *const *inputs, int nin, const char *series_uid, struct geom_only *g, char *err,
                          size_t errlen)
{
  struct stat st;
  if (nin == 1 && cli_is_nifti_name(inputs[0]) && !stat(inputs[0], &st) && S_ISREG(st.st_mode)) {
    struct volume v = {0};
    int rc = nii_read_volume(inputs[0], &v, err, errlen);
    if (rc) return rc;
    memcpy(g->dim, v.dim, sizeof g->dim);
    vol_mat_copy(g->m, v.ijk_to_lps);
    vol_free(&v);
    return 0;
  }
  struct series_opts so;
  struct series_sink sink = {geom_begin, NULL, g};
  struct volume v = {0};
  series_opts_default(&so);
  so.sink = &sink;
  so.series_uid = series_uid;
  int rc = series_load(inputs, nin, &so, &v, NULL, err, errlen);
  vol_free(&v);
  if (rc == TP_ECANCELED) return 0;
  return rc ? rc : tp_fail(err, errlen, TP_EINTERNAL, "series geometry not reported");
}

/* 1 if LPS point p falls in a voxel of the grid (as seg rounds it), its voxel in v */
static int inside(const int dim[3], const double m[4][4], const double p[3], int v[3])
{
  double inv[4][4], q[3];
  if (vol_mat_invert(inv, m)) return 0;
  vol_mat_apply(inv, p, q);
  int in = 1;
  for (int a = 0; a < 3; a++) {
    v[a] = (int)lround(q[a]);
    in &= v[a] >= 0 && v[a] < dim[a];
  }
  return in;
}

/* The message of a seed outside the volume, in the user's terms: the frame it was given in, and
 * whether the RAS mirror (x, y negated) would be inside. */
static void seed_outside(char *err, size_t errlen, const char *given, const double in[3], const int dim[3],
                         const double m[4][4], const double lps[3])
{
  double mir[3] = {-lps[0], -lps[1], lps[2]}, lo[3], hi[3];
  int v[3];
  for (int a = 0; a < 3; a++) lo[a] = HUGE_VAL, hi[a] = -HUGE_VAL;
  for (int c = 0; c < 8; c++) { /* the volume's LPS box, from its corner voxel centres */
    double ijk[3] = {c & 1 ? dim[0] - 1 : 0, c & 2 ? dim[1] - 1 : 0, c & 4 ? dim[2] - 1 : 0}, p[3];
    vol_mat_apply(m, ijk, p);
    for (int a = 0; a < 3; a++) lo[a] = fmin(lo[a], p[a]), hi[a] = fmax(hi[a], p[a]);
  }
  int mi = inside(dim, m, mir, v);
  char tail[400];
  if (mi && !strcmp(given, "seed-ras"))
    snprintf(tail, sizeof tail, "; its mirror (x, y negated: the coordinates read as LPS, %.1f, %.1f, %.1f) "
             "would be inside, at voxel (%d, %d, %d): if they are DICOM (LPS) coordinates, give them with --seed-mm",
             mir[0], mir[1], mir[2], v[0], v[1], v[2]);
  else if (mi)
    snprintf(tail, sizeof tail, "; its RAS mirror (x, y negated: LPS %.1f, %.1f, %.1f) would be inside, at voxel "
             "(%d, %d, %d): if the coordinates come from a NIfTI viewer (RAS), give them with --seed-ras",
             mir[0], mir[1], mir[2], v[0], v[1], v[2]);
  else snprintf(tail, sizeof tail, "; its RAS mirror (x, y negated) is outside too");
  tp_fail(err, errlen, TP_ESEED,
          "seed --%s %.1f,%.1f,%.1f (LPS %.1f, %.1f, %.1f mm) is outside the volume (LPS x %.1f..%.1f, "
          "y %.1f..%.1f, z %.1f..%.1f mm)%s",
          given, in[0], in[1], in[2], lps[0], lps[1], lps[2], lo[0], hi[0], lo[1], hi[1], lo[2], hi[2], tail);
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
  const char *out_path = NULL, *report = NULL, *seed_opt = NULL, *series_uid = NULL;
  double seed_in[3] = {0, 0, 0};
  struct pipe_segment_report rep;
  memset(&rep, 0, sizeof rep);
  int have_profile = 0, have_method = 0, id;
  char err[1024] = "";
  /* memory: every block from 128 KiB up is its own mapping (no dynamic threshold, as in tetra), so
   * the arrays a stage frees go back to the system before the next stage allocates: with glibc's
   * default, freeing mr-brain's MRF start raises the threshold and the LBF's fields then reuse
   * a heap that stays resident (a 9 % noise phantom: 111.6 MB peak against 102.3) */
  mallopt(M_MMAP_THRESHOLD, 128 * 1024);
  mallopt(M_TRIM_THRESHOLD, 256 * 1024);
  int rc = 0;
  struct cli c;
  cli_init(&c, &seg_cmd, argc, argv);
  while ((id = cli_next(&c)) > 0) {
    const char *v = c.val;
    double *d = NULL;
    switch (id) {
    case O_OUT: out_path = v; break;
    case O_REPORT: report = v; break;
    case O_SERIES: series_uid = v; break;
    case O_PROFILE:
      if (seg_parse_profile(v, &o.profile)) return cli_bad_value(&c, "mr-brain, ct-bone, ct-organ or generic");
      have_profile = 1;
      break;
    case O_METHOD:
      if (seg_parse_method(v, &o.method))
        return cli_bad_value(&c, "lbf, lbf-const, kmeans, fcm, kfcm, flicm, aco, mrf, otsu, kapur, fwe, cheng, region, watershed or graphcut");
      have_method = 1;
      break;
    case O_SEED_MM: case O_SEED_RAS: case O_SEED_VOXEL:
      if (seed_opt) return cli_usage_error(&c, "one seed only (--%s and --%s given)", seed_opt, c.opt);
      if (cli_triple(v, seed_in)) return cli_bad_value(&c, "three numbers x,y,z");
      seed_opt = c.opt;
      o.has_seed = 1;
      break;
    case O_SIGMA: d = &o.lbf.sigma_mm; break;
    case O_LAMBDA: d = &o.lbf.lambda1; break;
    case O_NU: d = &o.lbf.nu; break;
    case O_MU: d = &o.lbf.mu; break;
    case O_TAU0: d = &o.lbf.tau0; break;
    case O_EPS: d = &o.lbf.eps; break;
    case O_CONV_TOL: d = &o.lbf.conv_tol; break;
    case O_FIT_PRIOR: d = &o.lbf.fit_prior; break;
    case O_FIT_SHRINK: d = &o.lbf.fit_shrink; break;
    case O_BONE_HU: d = &o.bone_hu; break;
    case O_BAND_MM: d = &o.band_mm; break;
    case O_MIN_COMP: d = &o.min_component_mm3; break;
    case O_RG_K: d = &o.rg_k; break;
    case O_RG_TOL: d = &o.rg_tol; break;
    case O_RG_RADIUS: d = &o.rg_radius_mm; break;
    case O_OPEN: if (cli_int(v, 0, 1000000000L, &o.open_layers)) return cli_bad_value(&c, "an integer >= 0"); break;
    case O_MAX_ITER: if (cli_int(v, 0, 1000000000L, &o.lbf.max_iter)) return cli_bad_value(&c, "an integer >= 0"); break;
    case O_CONV_WINDOW: if (cli_int(v, 1, 1000000000L, &o.lbf.conv_window)) return cli_bad_value(&c, "an integer >= 1"); break;
    case O_THREADS: if (cli_int(v, -1000000000L, 1000000000L, &o.lbf.nthreads)) return cli_bad_value(&c, "an integer"); break;
    case O_NO_COARSE: o.lbf.coarse_fit = 0; break;
    case O_RANDOM_SEED: {
      double n;
      if (cli_num(v, 0, 4294967295.0, &n) || n != floor(n)) return cli_bad_value(&c, "an integer 0..4294967295");
      o.random_seed = (unsigned long)n;
      break;
    }
    default: break;
    }
    if (d && cli_num(v, -HUGE_VAL, HUGE_VAL, d)) return cli_bad_value(&c, "a number");
    if (id == O_LAMBDA) o.lbf.lambda2 = o.lbf.lambda1;
  }
  if (id == CLI_EXIT) return c.status;
  if (!c.nops) return cli_usage_error(&c, "no INPUT given");
  if (!out_path) return cli_usage_error(&c, "-o MASK.nii[.gz] is required");
  if (!have_profile) return cli_usage_error(&c, "--profile is required");
  if (!cli_is_nifti_name(out_path))
    return cli_usage_error(&c, "-o %s: the mask is a NIfTI file, named .nii or .nii.gz", out_path);
  int takes_seed = o.profile == SEG_CT_ORGAN || seg_method_is_seeded(o.method);
  if (!takes_seed && o.has_seed)
    return cli_usage_error(&c, "--%s: %s%s%s takes no seed (seeds are for ct-organ, --method region, watershed and graphcut)", seed_opt,
                           seg_profile_name(o.profile), have_method ? " with --method " : "",
                           have_method ? seg_method_name(o.method) : "");
  if (takes_seed && !o.has_seed)
    return cli_usage_error(&c, "%s needs a seed: --seed-mm x,y,z (LPS), --seed-ras x,y,z or --seed-voxel i,j,k",
                           seg_method_is_seeded(o.method) ? (o.method == SEG_M_REGION ? "--method region" :
                                                             o.method == SEG_M_WATERSHED ? "--method watershed" : "--method graphcut")
                                                          : "ct-organ");
  const char *const *inputs = (const char *const *)c.ops;
  int nin = c.nops;
  struct geom_only g = {{0, 0, 0}, {{0}}};
  if (seed_opt && !strcmp(seed_opt, "seed-voxel")) {
    if ((rc = input_geometry(inputs, nin, series_uid, &g, err, sizeof err))) goto fail;
    int vi[3];
    for (int a = 0; a < 3; a++) {
      vi[a] = (int)lround(seed_in[a]);
      if (seed_in[a] != vi[a] || vi[a] < 0 || vi[a] >= g.dim[a]) {
        rc = tp_fail(err, sizeof err, TP_ESEED, "seed voxel %g,%g,%g is outside the %dx%dx%d grid (0-based indices)",
                     seed_in[0], seed_in[1], seed_in[2], g.dim[0], g.dim[1], g.dim[2]);
        goto fail;
      }
    }
    vol_mat_apply(g.m, seed_in, o.seed_lps);
  } else if (seed_opt && !strcmp(seed_opt, "seed-ras")) {
    o.seed_lps[0] = -seed_in[0], o.seed_lps[1] = -seed_in[1], o.seed_lps[2] = seed_in[2];
  } else if (seed_opt) memcpy(o.seed_lps, seed_in, sizeof o.seed_lps);

  struct cli_progress pr;
  cli_progress_init(&pr, &c, seg_stages, 3);
  po.inputs = inputs;
  po.ninputs = nin;
  po.series_uid = series_uid;
  po.seg = o;
  po.out_path = out_path;
  po.progress = (struct pipe_progress){cli_progress_fn, &pr};
  if (o.lbf.nthreads > 0) po.threads = o.lbf.nthreads; /* the decoding too */
  rc = pipe_segment(&po, NULL, &rep, err, sizeof err);
  int v3[3];
  if (rc == TP_ESEED && rep.dim[0] > 0 && !inside(rep.dim, rep.ijk_to_lps, o.seed_lps, v3))
    seed_outside(err, sizeof err, seed_opt, seed_in, rep.dim, rep.ijk_to_lps, o.seed_lps);
fail:;
  cJSON *j = report_json(&rep.seg, out_path, rc, err);
  if (j && !rc && o.has_seed) cJSON_AddItemToObject(j, "seed_lps_mm", cJSON_CreateDoubleArray(o.seed_lps, 3));
  char *txt = cJSON_PrintUnformatted(j);
  cJSON_Delete(j);
  if (txt) printf("%s\n", txt);
  else if (!rc) rc = TP_ENOMEM;
  if (report && txt) {
    FILE *f = fopen(report, "w");
    if (!f || fputs(txt, f) < 0 || fputc('\n', f) < 0) {
      fprintf(stderr, "tetrapacs-worker segment: cannot write report %s\n", report);
      if (!rc) rc = TP_EIO;
    }
    if (f && fclose(f) && !rc) rc = TP_EIO;
  }
  free(txt);
  if (rc) fprintf(stderr, "tetrapacs-worker segment: %s: %s\n", tp_strerror(rc), err[0] ? err : tp_strerror(rc));
  return tp_err_exit(rc);
}

/* ---- aom ---- */

enum { A_LABELS = 256 };

static const struct cli_opt aom_opts_table[] = {
  {A_LABELS, "labels", 0, "A[:B],...", "label A of the first image against label B of the second\n"
                                       "(B = A when omitted); default: every label of the first", 0},
  {0, NULL, 0, NULL, NULL, 0},
};

static const struct cli_cmd aom_cmd = {
  "aom", "A.nii[.gz] B.nii[.gz]",
  "  A, B                      label images (NIfTI); B is mapped onto A's grid through both\n"
  "                            geometries (nearest neighbour)\n",
  aom_opts_table,
  "Prints one JSON object: per pair AOM = 2|A n B| / (|A| + |B|) (eq. 26, the Dice coefficient)\n"
  "and the voxel counts; a label an image does not use is refused (exit 2), not scored 0.\n", 0,
};

/* the labels an image uses, as "1 2 3" */
static void used_list(const uint8_t *seen, char *buf, size_t n)
{
  size_t k = 0;
  buf[0] = 0;
  for (int l = 1; l < 256 && k + 5 < n; l++)
    if (seen[l]) k += (size_t)snprintf(buf + k, n - k, "%s%d", k ? " " : "", l);
  if (!k) snprintf(buf, n, "none");
}

/* m's voxels equal to l as label 1, on m's grid */
static int binary(const struct mask *m, int l, struct mask *out)
{
  int rc = mask_alloc(out, m->dim);
  if (rc) return rc;
  vol_mat_copy(out->ijk_to_lps, m->ijk_to_lps);
  size_t N = vol_nvox3(m->dim);
  for (size_t v = 0; v < N; v++) out->data[v] = m->data[v] == l;
  return 0;
}

int cmd_aom(int argc, char **argv)
{
  int la[256], lb[256], nl = 0, id;
  struct cli c;
  cli_init(&c, &aom_cmd, argc, argv);
  while ((id = cli_next(&c)) > 0)
    if (id == A_LABELS && cli_label_pairs(c.val, la, lb, 256, &nl))
      return cli_bad_value(&c, "labels 1..255 as A or A:B, comma-separated");
  if (id == CLI_EXIT) return c.status;
  if (c.nops != 2) return cli_usage_error(&c, "two label images expected (%d given)", c.nops);
  const char *pa = c.ops[0], *pb = c.ops[1];
  struct mask a = {0}, b = {0}, ba = {0}, bb = {0};
  struct aom_result res[256];
  char err[1200] = "";
  uint8_t sa[256] = {0}, sb[256] = {0};
  cJSON *j = NULL;
  int rc = nii_read_mask(pa, &a, err, sizeof err);
  if (!rc) rc = nii_read_mask(pb, &b, err, sizeof err);
  if (rc) goto fail;
  for (size_t v = 0; v < vol_nvox3(a.dim); v++) sa[a.data[v]] = 1;
  for (size_t v = 0; v < vol_nvox3(b.dim); v++) sb[b.data[v]] = 1;
  if (!nl)
    for (int l = 1; l < 256; l++)
      if (sa[l]) la[nl] = lb[nl] = l, nl++;
  for (int i = 0; i < nl; i++) {
    char used[1024];
    const char *img = !sa[la[i]] ? pa : !sb[lb[i]] ? pb : NULL;
    if (!img) continue;
    used_list(img == pa ? sa : sb, used, sizeof used);
    rc = tp_fail(err, sizeof err, TP_EINVAL, "label %d is not used in %s (its labels: %s); give the pairs "
                 "to compare with --labels A:B", img == pa ? la[i] : lb[i], img, used);
    goto fail;
  }
  for (int i = 0; i < nl && !rc; i++) {
    int one = 1;
    if (la[i] == lb[i]) rc = aom_compute(&a, &b, &la[i], 1, &res[i]);
    else {
      rc = binary(&a, la[i], &ba);
      if (!rc) rc = binary(&b, lb[i], &bb);
      if (!rc) rc = aom_compute(&ba, &bb, &one, 1, &res[i]);
      mask_free(&ba);
      mask_free(&bb);
    }
  }
  if (rc) goto fail;
  j = cJSON_CreateObject();
  if (!j) goto oom;
  cJSON_AddStringToObject(j, "command", "aom");
  cJSON_AddStringToObject(j, "a", pa);
  cJSON_AddStringToObject(j, "b", pb);
  cJSON *arr = cJSON_AddArrayToObject(j, "labels");
  if (!arr) goto oom;
  double sum = 0;
  for (int i = 0; i < nl; i++) {
    cJSON *o = cJSON_CreateObject();
    if (!o) goto oom;
    cJSON_AddItemToArray(arr, o);
    cJSON_AddNumberToObject(o, "label_a", la[i]);
    cJSON_AddNumberToObject(o, "label_b", lb[i]);
    cJSON_AddNumberToObject(o, "aom", res[i].aom);
    cJSON_AddNumberToObject(o, "voxels_a", (double)res[i].na);
    cJSON_AddNumberToObject(o, "voxels_b", (double)res[i].nb);
    cJSON_AddNumberToObject(o, "voxels_both", (double)res[i].nab);
    sum += res[i].aom;
  }
  cJSON_AddNumberToObject(j, "mean_aom", nl ? sum / nl : 0);
  mask_free(&a);
  mask_free(&b);
  return tp_err_exit(cmd_print_json("aom", j));
oom:
  cJSON_Delete(j);
  rc = tp_fail(err, sizeof err, TP_ENOMEM, "out of memory");
fail:
  fprintf(stderr, "tetrapacs-worker aom: %s: %s\n", tp_strerror(rc), err[0] ? err : tp_strerror(rc));
  mask_free(&a);
  mask_free(&b);
  return tp_err_exit(rc);
}
