/* cmd_run: `tetrapacs-worker run JOB.json`, one job of tetrapacsd's worker pool (docs/jobs.md).
 *
 * Reads and validates the spec (jobspec.h), ties its life to the server's (PR_SET_PDEATHSIG,
 * then the parent checked), applies the spec's limits to itself (address space, niceness; the
 * thread count goes to every stage through the options), loads exactly series_dir/files, and
 * runs pipe_segment and (with "mesh") pipe_mesh - the functions `segment` and `mesh` run
 * offline, so a job's mask is the offline `segment`'s and its mesh the offline `mesh` of that
 * mask file, byte for byte. Event lines (wevent.h) are the only
 * output on stdout; human messages go to stderr.
 *
 * DESIGN: outputs are written as .tmp-<job>-<name> in output_dir (the suffix kept, so that the
 * writers' ".gz" rule holds), each fsynced and hashed, and renamed to its name only when every
 * stage succeeded: report.json is removed first and renamed last, so its presence marks a
 * complete result and a crash never leaves one that looks complete. Any error removes the
 * temporaries; so does SIGTERM / SIGINT (the handler unlinks and _exits); after a SIGKILL the
 * server's recovery removes .tmp-* files. */
#include <cjson/cJSON.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

/* header-only: XXH3 is compiled into this file (libxxhash-dev's xxhash.h, no library to link) */
#define XXH_INLINE_ALL
#include <xxhash.h>

#include "version.h"
#include "clock.h"
#include "cli.h"
#include "cmd.h"
#include "jobspec.h"
#include "nii.h"
#include "pipe.h"
#include "tp_err.h"
#include "wevent.h"

#define SPEC_MAX (16 << 20) /* bytes of JOB.json */
#define NOUT 4              /* mask, mesh, report, volume */

/* volume: the series as loaded (the viewer's slices under the mask; GET .../volume) */
static const char *const out_names[NOUT] = {"mask.nii.gz", "mesh.vtu", "report.json", "volume.nii.gz"};
static const char *const out_kinds[NOUT] = {"mask", "mesh", "report", "volume"};

/* The temporaries, for the signal handler: fixed arrays so that unlink needs no allocation. */
static char tmp_paths[NOUT][PATH_MAX];
static volatile sig_atomic_t tmp_live[NOUT];

static void remove_temps(void)
{
  for (int i = 0; i < NOUT; i++)
    if (tmp_live[i]) {
      unlink(tmp_paths[i]);
      tmp_live[i] = 0;
    }
}

static void on_signal(int sig)
{
  for (int i = 0; i < NOUT; i++)
    if (tmp_live[i]) unlink(tmp_paths[i]);
  (void)sig;
  _exit(tp_err_exit(TP_ECANCELED));
}

/* ---- events ---- */

/* Stage weights in the whole job's fraction (measured shares of a CT job, roughly). */
static const struct {
  const char *stage;
  double w;
  int mesh; /* only in mesh jobs */
} weights[] = {
  {"volume", 0.10, 0},  {"segment", 0.45, 0}, {"surface", 0.05, 1}, {"remesh", 0.25, 1},
  {"tetrahedra", 0.08, 1}, {"check", 0.04, 1}, {"write", 0.03, 0},
};

struct run {
  const struct jobspec *js;
  int64_t job;
  const char *stage;   /* the stage running (for the error line) */
  double stage_t0, done_w, total_w;
  double fraction;     /* the last one said */
  struct pipe_segment_report *seg;
  struct pipe_mesh_report *mesh;
  cJSON *timings;      /* seconds per stage, into report.json */
  int write_failed;    /* stdout gone: nothing more to say */
};

static void emit(struct run *r, const struct wevent *ev, const cJSON *figures)
{
  if (r->write_failed) return;
  int rc = wevent_write(stdout, ev, figures);
  if (rc == TP_EIO) r->write_failed = 1; /* the server is gone; PDEATHSIG follows */
  else if (rc) fprintf(stderr, "tetrapacs-worker run: event not written: %s\n", tp_strerror(rc));
}

static void ev_init(struct wevent *ev, const struct run *r, enum wevent_kind k, const char *stage)
{
  memset(ev, 0, sizeof *ev);
  ev->kind = k;
  ev->job_id = r->job;
  if (stage) snprintf(ev->stage, sizeof ev->stage, "%s", stage);
}

static double weight(const char *stage)
{
  for (size_t i = 0; i < sizeof weights / sizeof weights[0]; i++)
    if (!strcmp(weights[i].stage, stage)) return weights[i].w;
  return 0;
}

/* The figures of a stage that has just ended, from the reports pipe filled before telling. */
static cJSON *figures(const struct run *r, const char *stage)
{
  cJSON *f = cJSON_CreateObject();
  if (!f) return NULL;
  if (!strcmp(stage, "volume")) {
    const struct pipe_segment_report *s = r->seg;
    cJSON_AddItemToObject(f, "dim", cJSON_CreateIntArray(s->dim, 3));
    double sp[3];
    vol_spacing(s->ijk_to_lps, sp);
    cJSON_AddItemToObject(f, "spacing_mm", cJSON_CreateDoubleArray(sp, 3));
    cJSON_AddNumberToObject(f, "files", s->series.nfiles);
    cJSON_AddStringToObject(f, "modality", s->series.modality);
  } else if (!strcmp(stage, "segment")) {
    const struct seg_report *s = &r->seg->seg;
    cJSON_AddStringToObject(f, "method", s->method ? s->method : "");
    cJSON *lv = cJSON_AddArrayToObject(f, "label_voxels");
    for (int i = 0; i < 4; i++) cJSON_AddItemToArray(lv, cJSON_CreateNumber((double)s->label_voxels[i]));
    if (s->lbf_ran) {
      cJSON_AddNumberToObject(f, "lbf_iterations", s->lbf.iterations);
      cJSON_AddBoolToObject(f, "lbf_converged", s->lbf.converged);
    }
  } else if (!strcmp(stage, "surface")) {
    cJSON_AddNumberToObject(f, "triangles", r->mesh->mc_triangles);
    cJSON_AddNumberToObject(f, "components", r->mesh->surface.components);
    cJSON_AddNumberToObject(f, "genus", r->mesh->surface.genus);
    if (r->mesh->clean.ran) { /* the mask's topology before its cleaning */
      cJSON_AddNumberToObject(f, "components_before_clean", r->mesh->clean.components_before);
      cJSON_AddNumberToObject(f, "genus_before_clean", r->mesh->clean.genus_before);
    }
  } else if (!strcmp(stage, "remesh")) {
    cJSON_AddNumberToObject(f, "triangles", r->mesh->surface.nt);
    cJSON_AddNumberToObject(f, "edge_mm", r->mesh->edge_mm);
    cJSON_AddNumberToObject(f, "min_angle", r->mesh->remesh.min_angle);
  } else if (!strcmp(stage, "tetrahedra")) {
    const struct pipe_tetra_report *t = &r->mesh->tetra;
    cJSON_AddNumberToObject(f, "vertices", t->vertices);
    cJSON_AddNumberToObject(f, "tets", t->tets);
    cJSON_AddNumberToObject(f, "steiner", t->cdt.steiner);
    cJSON_AddBoolToObject(f, "degraded", t->degraded);
  } else if (!strcmp(stage, "check")) {
    const struct tetmesh_report *c = &r->mesh->tetra.check;
    cJSON_AddNumberToObject(f, "min_dihedral", c->min_dihedral);
    cJSON_AddNumberToObject(f, "max_dihedral", c->max_dihedral);
    cJSON_AddNumberToObject(f, "volume_mm3", c->volume);
  }
  return f;
}

static void on_progress(void *ctx, const char *stage, double frac)
{
  struct run *r = ctx;
  struct wevent ev;
  double now = clock_now();
  if (frac <= 0) {
    r->stage = stage;
    r->stage_t0 = now;
    ev_init(&ev, r, WEV_STAGE, stage);
    emit(r, &ev, NULL);
  }
  double w = weight(stage);
  if (frac >= 1) {
    double secs = now - r->stage_t0;
    cJSON *fig = figures(r, stage);
    ev_init(&ev, r, WEV_STAGE_DONE, stage);
    ev.seconds = secs;
    emit(r, &ev, fig);
    cJSON_Delete(fig);
    if (r->timings) cJSON_AddNumberToObject(r->timings, stage, secs);
    /* degraded, said where it is found: the quality stage's fallback after "tetrahedra", the
     * quality bar after "check" */
    const char *why = NULL;
    if (r->mesh && !strcmp(stage, "tetrahedra") && r->mesh->tetra.degraded) why = r->mesh->tetra.reason;
    if (r->mesh && !strcmp(stage, "check") && r->mesh->tetra.below_bar) why = r->mesh->tetra.bar_reason;
    if (why) {
      ev_init(&ev, r, WEV_WARNING, stage);
      snprintf(ev.message, sizeof ev.message, "degraded: %s", why);
      emit(r, &ev, NULL);
      fprintf(stderr, "tetrapacs-worker run: job %lld: %s\n", (long long)r->job, ev.message);
    }
    r->done_w += w;
  }
  if (frac <= 0) return; /* a stage's start moves nothing: its "stage" line says it */
  double f = (r->done_w + (frac < 1 ? w * frac : 0)) / r->total_w;
  f = !strcmp(stage, "write") && frac >= 1 ? 1.0 : round(fmin(1.0, fmax(0.0, f)) * 1e4) / 1e4;
  /* never backwards (a profile may run the level set twice), and within a stage at most one line
   * per 1 % of the job (the LBF tells every iteration) */
  if (f < r->fraction || (frac < 1 && f < r->fraction + 0.01)) return;
  r->fraction = f;
  ev_init(&ev, r, WEV_PROGRESS, stage);
  ev.fraction = f;
  emit(r, &ev, NULL);
}

/* ---- the spec's params into the pipeline's options (the `segment` / `mesh` options they mirror) ---- */

static double num(const cJSON *o, const char *k, double dflt)
{
  const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, k);
  return cJSON_IsNumber(v) ? v->valuedouble : dflt;
}

static int seg_opts_from(const struct jobspec *js, struct seg_opts *o, char *err, size_t errlen)
{
  const cJSON *p = js->params;
  int rc = seg_parse_profile(js->profile, &o->profile);
  if (rc) return tp_fail(err, errlen, rc, "profile: unknown \"%s\"", js->profile);
  const cJSON *m = cJSON_GetObjectItemCaseSensitive(p, "method");
  if (cJSON_IsString(m) && (rc = seg_parse_method(m->valuestring, &o->method)))
    return tp_fail(err, errlen, rc, "params.method: unknown \"%s\"", m->valuestring);
  const cJSON *seed = cJSON_GetObjectItemCaseSensitive(p, "seed_mm");
  if (cJSON_IsArray(seed) && cJSON_GetArraySize(seed) == 3) {
    for (int a = 0; a < 3; a++) o->seed_lps[a] = cJSON_GetArrayItem(seed, a)->valuedouble;
    o->has_seed = 1;
  }
  const cJSON *l = cJSON_GetObjectItemCaseSensitive(p, "lbf");
  if (l) {
    struct lbf_params *b = &o->lbf;
    b->sigma_mm = num(l, "sigma", b->sigma_mm);
    b->lambda1 = b->lambda2 = num(l, "lambda", b->lambda1); /* as `segment --lambda` */
    b->nu = num(l, "nu", b->nu);
    b->mu = num(l, "mu", b->mu);
    b->tau0 = num(l, "tau0", b->tau0);
    b->eps = num(l, "eps", b->eps);
    b->max_iter = (int)num(l, "max_iter", b->max_iter);
    b->conv_tol = num(l, "conv_tol", b->conv_tol);
    b->conv_window = (int)num(l, "conv_window", b->conv_window);
    b->fit_prior = num(l, "fit_prior", b->fit_prior);
    b->fit_shrink = num(l, "fit_shrink", b->fit_shrink);
    const cJSON *c = cJSON_GetObjectItemCaseSensitive(l, "coarse");
    if (cJSON_IsBool(c)) b->coarse_fit = cJSON_IsTrue(c);
  }
  return 0;
}

static int flag(const cJSON *o, const char *k, int dflt)
{
  const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, k);
  return cJSON_IsBool(v) ? cJSON_IsTrue(v) : dflt;
}

/* o->clean holds the profile's thresholds already; params.mesh.clean's keys replace them one by
 * one, as `mesh --profile P --min-component-mm3 V ...` does */
static void mesh_opts_from(const struct jobspec *js, struct pipe_mesh_opts *o)
{
  const cJSON *m = cJSON_GetObjectItemCaseSensitive(js->params, "mesh");
  if (!m) return;
  o->label = (int)num(m, "label", o->label);
  o->edge_mm = num(m, "edge_mm", o->edge_mm);
  o->cdt.radius_edge = num(m, "radius_edge", o->cdt.radius_edge);
  o->cdt.min_dihedral = num(m, "min_dihedral", o->cdt.min_dihedral);
  o->cdt.max_steiner = (int)num(m, "max_steiner", o->cdt.max_steiner);
  const cJSON *c = cJSON_GetObjectItemCaseSensitive(m, "clean");
  if (!c) return;
  struct clean_opts *k = &o->clean;
  k->enabled = flag(c, "enabled", k->enabled);
  k->min_component_mm3 = num(c, "min_component_mm3", k->min_component_mm3);
  k->fill_cavities = flag(c, "fill_cavities", k->fill_cavities);
  k->close_mm = num(c, "close_mm", k->close_mm);
  k->open_mm = num(c, "open_mm", k->open_mm);
  k->max_piece_mm3 = num(c, "max_piece_mm3", k->max_piece_mm3);
}

/* The parameters as run, defaults included, for report.json. */
static cJSON *params_used(const struct seg_opts *s, const struct pipe_mesh_opts *m, int meshed)
{
  cJSON *o = cJSON_CreateObject();
  if (!o) return NULL;
  cJSON_AddStringToObject(o, "profile", seg_profile_name(s->profile));
  cJSON_AddStringToObject(o, "method", seg_method_name(s->method));
  if (s->has_seed) cJSON_AddItemToObject(o, "seed_mm", cJSON_CreateDoubleArray(s->seed_lps, 3));
  cJSON *l = cJSON_AddObjectToObject(o, "lbf");
  cJSON_AddNumberToObject(l, "sigma", s->lbf.sigma_mm);
  cJSON_AddNumberToObject(l, "lambda", s->lbf.lambda1);
  cJSON_AddNumberToObject(l, "nu", s->lbf.nu);
  cJSON_AddNumberToObject(l, "mu", s->lbf.mu);
  cJSON_AddNumberToObject(l, "tau0", s->lbf.tau0);
  cJSON_AddNumberToObject(l, "eps", s->lbf.eps);
  cJSON_AddNumberToObject(l, "max_iter", s->lbf.max_iter);
  cJSON_AddNumberToObject(l, "conv_tol", s->lbf.conv_tol);
  cJSON_AddNumberToObject(l, "conv_window", s->lbf.conv_window);
  cJSON_AddNumberToObject(l, "fit_prior", s->lbf.fit_prior);
  cJSON_AddNumberToObject(l, "fit_shrink", s->lbf.fit_shrink); /* -1: the profile's choice */
  cJSON_AddBoolToObject(l, "coarse", s->lbf.coarse_fit);
  if (meshed) {
    cJSON *q = cJSON_AddObjectToObject(o, "mesh");
    cJSON_AddNumberToObject(q, "label", m->label);
    cJSON_AddNumberToObject(q, "edge_mm", m->edge_mm); /* -1: 2 x the smallest voxel spacing */
    cJSON_AddNumberToObject(q, "radius_edge", m->cdt.radius_edge);
    cJSON_AddNumberToObject(q, "min_dihedral", m->cdt.min_dihedral);
    cJSON_AddNumberToObject(q, "max_steiner", m->cdt.max_steiner); /* 0: 20 x surface vertices */
    /* the profile's thresholds (clean.h) with params.mesh.clean over them */
    cJSON *c = cJSON_AddObjectToObject(q, "clean");
    cJSON_AddBoolToObject(c, "enabled", m->clean.enabled);
    cJSON_AddNumberToObject(c, "min_component_mm3", m->clean.min_component_mm3);
    cJSON_AddBoolToObject(c, "fill_cavities", m->clean.fill_cavities);
    cJSON_AddNumberToObject(c, "close_mm", m->clean.close_mm);
    cJSON_AddNumberToObject(c, "open_mm", m->clean.open_mm);
    cJSON_AddNumberToObject(c, "max_piece_mm3", m->clean.max_piece_mm3);
  }
  return o;
}

/* ---- files ---- */

static int read_spec(const char *path, char **out, char *err, size_t errlen)
{
  FILE *f = fopen(path, "rb");
  if (!f) return tp_fail(err, errlen, errno == ENOENT ? TP_ENOENT : TP_EIO, "%s: %s", path, strerror(errno));
  char *b = malloc(SPEC_MAX + 1);
  size_t n = b ? fread(b, 1, SPEC_MAX + 1, f) : 0;
  int bad = ferror(f);
  fclose(f);
  if (!b) return tp_fail(err, errlen, TP_ENOMEM, "out of memory");
  if (bad || n > SPEC_MAX) {
    free(b);
    return tp_fail(err, errlen, bad ? TP_EIO : TP_EJOB, "%s: %s", path, bad ? "read error" : "spec: over 16 MiB");
  }
  b[n] = 0;
  if (memchr(b, 0, n)) {
    free(b);
    return tp_fail(err, errlen, TP_EJOB, "spec: a NUL byte in the text");
  }
  *out = b;
  return 0;
}

/* mkdir -p with mode 0755. */
static int make_dirs(const char *dir, char *err, size_t errlen)
{
  char p[PATH_MAX];
  if (snprintf(p, sizeof p, "%s", dir) >= (int)sizeof p) return tp_fail(err, errlen, TP_EPATH, "output_dir too long");
  for (char *c = p + 1;; c++) {
    if (*c == '/' || !*c) {
      char keep = *c;
      *c = 0;
      if (mkdir(p, 0755) && errno != EEXIST)
        return tp_fail(err, errlen, errno == ENOSPC ? TP_ENOSPC : TP_EIO, "output_dir: mkdir %s: %s", p,
                       strerror(errno));
      *c = keep;
      if (!keep) break;
    }
  }
  struct stat st;
  if (stat(p, &st) || !S_ISDIR(st.st_mode))
    return tp_fail(err, errlen, TP_EIO, "output_dir %s: not a directory", p);
  return 0;
}

static int sync_dir(const char *dir, char *err, size_t errlen)
{
  int fd = open(dir, O_RDONLY | O_DIRECTORY);
  if (fd < 0 || fsync(fd)) {
    int e = errno;
    if (fd >= 0) close(fd);
    return tp_fail(err, errlen, TP_EIO, "fsync of %s: %s", dir, strerror(e));
  }
  close(fd);
  return 0;
}

/* fsync of a written file, then its size and XXH3-128 (canonical hex, as the store's). */
static int seal(const char *path, struct wevent_file *wf, char *err, size_t errlen)
{
  int fd = open(path, O_RDONLY);
  if (fd < 0) return tp_fail(err, errlen, TP_EIO, "%s: %s", path, strerror(errno));
  int rc = 0;
  XXH3_state_t *h = XXH3_createState();
  if (!h || XXH3_128bits_reset(h) != XXH_OK) {
    rc = tp_fail(err, errlen, TP_ENOMEM, "out of memory");
    goto out;
  }
  if (fsync(fd)) {
    rc = tp_fail(err, errlen, errno == ENOSPC ? TP_ENOSPC : TP_EIO, "fsync of %s: %s", path, strerror(errno));
    goto out;
  }
  char buf[1 << 16];
  int64_t size = 0;
  for (;;) {
    ssize_t n = read(fd, buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      rc = tp_fail(err, errlen, TP_EIO, "%s: %s", path, strerror(errno));
      goto out;
    }
    if (n == 0) break;
    XXH3_128bits_update(h, buf, (size_t)n);
    size += n;
  }
  XXH128_canonical_t c;
  XXH128_canonicalFromHash(&c, XXH3_128bits_digest(h));
  for (int i = 0; i < 16; i++) snprintf(wf->hash + 2 * i, 3, "%02x", c.digest[i]);
  wf->size = size;
out:
  XXH3_freeState(h);
  close(fd);
  return rc;
}

/* ---- the job ---- */

/* run's usage through the one help writer (cli.h); its arguments are the job contract (one spec
 * path, a bad call answered by an error event), so it reads them itself and takes no progress
 * options: its stdout is the event protocol */
static const struct cli_opt run_opts[] = {{0, NULL, 0, NULL, NULL, 0}};
static const struct cli_cmd run_cmd = {
  "run", "JOB.json",
  "  JOB.json                  one job of the spec proto/job.schema.json\n", run_opts,
  "Event lines (proto/worker-events.schema.json) on stdout, messages on stderr; exit status 0 or\n"
  "the error's (proto/errors.md).\n", 1,
};

static void usage(FILE *f)
{
  if (f == stdout) cli_help(&run_cmd, f);
  else cli_synopsis(&run_cmd, f);
}

static int write_report(const char *path, cJSON *rep, char *err, size_t errlen)
{
  char *txt = cJSON_Print(rep);
  if (!txt) return tp_fail(err, errlen, TP_ENOMEM, "out of memory");
  FILE *f = fopen(path, "w");
  int rc = 0;
  if (!f || fputs(txt, f) < 0 || fputc('\n', f) < 0) rc = TP_EIO;
  if (f && fclose(f)) rc = TP_EIO;
  free(txt);
  if (rc) tp_fail(err, errlen, errno == ENOSPC ? TP_ENOSPC : TP_EIO, "%s: cannot write", path);
  return rc;
}

/* the job id a spec that failed validation gives, if any, for the error line; 0 if none */
static int64_t spec_job_id(const char *text)
{
  int64_t job = 0;
  cJSON *raw = cJSON_Parse(text);
  const cJSON *id = raw ? cJSON_GetObjectItemCaseSensitive(raw, "job_id") : NULL;
  if (cJSON_IsNumber(id) && id->valuedouble >= 1 && id->valuedouble <= 9007199254740991.0 &&
      id->valuedouble == floor(id->valuedouble))
    job = (int64_t)id->valuedouble;
  cJSON_Delete(raw);
  return job;
}

/* the spec's limits on this process: the address space (memory_mb), the niceness (only ever
 * lowered priority; a failure is said on stderr, not fatal) */
static int apply_limits(const struct jobspec *js, char *err, size_t errlen)
{
  if (js->memory_mb > 0) {
    struct rlimit rl;
    getrlimit(RLIMIT_AS, &rl);
    rlim_t want = (rlim_t)js->memory_mb << 20;
    if (rl.rlim_max != RLIM_INFINITY && want > rl.rlim_max) want = rl.rlim_max;
    rl.rlim_cur = want;
    if (setrlimit(RLIMIT_AS, &rl))
      return tp_fail(err, errlen, TP_ECONFIG, "limits.memory_mb: setrlimit: %s", strerror(errno));
  }
  errno = 0;
  int cur = getpriority(PRIO_PROCESS, 0);
  if (js->nice > cur && setpriority(PRIO_PROCESS, 0, js->nice)) /* only ever lowered priority */
    fprintf(stderr, "tetrapacs-worker run: setpriority(%d): %s\n", js->nice, strerror(errno));
  return 0;
}

/* inputs: exactly series_dir/name for each listed name, each a regular file; *out (js->nfiles
 * strings, each freed by the caller, as the array) is set before the first check */
static int list_inputs(const struct jobspec *js, const char ***out, char *err, size_t errlen)
{
  const char **inputs = *out = calloc(js->nfiles, sizeof *inputs);
  if (!inputs) return tp_fail(err, errlen, TP_ENOMEM, "out of memory");
  for (size_t i = 0; i < js->nfiles; i++) {
    char *p = NULL;
    struct stat st;
    if (asprintf(&p, "%s/%s", js->series_dir, js->files[i]) < 0) return tp_fail(err, errlen, TP_ENOMEM, "out of memory");
    inputs[i] = p;
    if (lstat(p, &st))
      return tp_fail(err, errlen, errno == ENOENT ? TP_ENOENT : TP_EIO, "files[%zu]: %s: %s", i, p, strerror(errno));
    if (!S_ISREG(st.st_mode)) return tp_fail(err, errlen, TP_EPATH, "files[%zu]: %s: not a regular file", i, p);
  }
  return 0;
}

/* the output directory and the temporaries' names, before any work */
static int prepare_outputs(const struct jobspec *js, char *err, size_t errlen)
{
  int rc;
  if ((rc = make_dirs(js->output_dir, err, errlen))) return rc;
  for (int i = 0; i < NOUT; i++)
    if (snprintf(tmp_paths[i], sizeof tmp_paths[i], "%s/.tmp-%lld-%s", js->output_dir, (long long)js->job_id,
                 out_names[i]) >= (int)sizeof tmp_paths[i])
      return tp_fail(err, errlen, TP_EPATH, "output_dir: too long");
  return 0;
}

/* report.json's content (docs/jobs.md): the job, the parameters given and used, the input, the
 * geometry, the stages' figures, the files written so far (nout) and the timings; NULL when out
 * of memory */
static cJSON *job_report(const struct run *r, const struct pipe_segment_opts *so, const struct pipe_mesh_opts *mo,
                         int meshing, const struct wevent_file *files, int nout, double t0)
{
  const struct jobspec *js = r->js;
  const struct pipe_segment_report *srep = r->seg;
  const struct pipe_mesh_report *mrep = r->mesh;
  int degraded = meshing && mrep->tetra.degraded;
  cJSON *report = cJSON_CreateObject();
  if (!report) return NULL;
  cJSON_AddNumberToObject(report, "job_id", (double)js->job_id);
  cJSON_AddStringToObject(report, "series_uid", js->series_uid);
  cJSON_AddStringToObject(report, "profile", js->profile);
  cJSON_AddStringToObject(report, "software", "tetrapacs-worker");
  cJSON_AddStringToObject(report, "version", TP_VERSION);
  cJSON_AddNumberToObject(report, "jobspec_version", JOBSPEC_VERSION);
  cJSON_AddItemToObject(report, "params", cJSON_Duplicate(js->params, 1));
  cJSON_AddItemToObject(report, "params_used", params_used(&so->seg, mo, meshing));
  cJSON_AddNumberToObject(report, "threads", js->threads);
  cJSON_AddBoolToObject(report, "degraded", degraded);
  if (degraded) cJSON_AddStringToObject(report, "degraded_reason", mrep->tetra.reason);
  cJSON *in = cJSON_AddObjectToObject(report, "input");
  cJSON_AddStringToObject(in, "series_dir", js->series_dir);
  cJSON_AddNumberToObject(in, "files", (double)js->nfiles);
  cJSON_AddStringToObject(in, "modality", srep->series.modality);
  cJSON_AddStringToObject(in, "transfer_syntax", srep->series.tsuid);
  cJSON_AddNumberToObject(in, "images", srep->series.nimages);
  cJSON_AddNumberToObject(in, "slice_step_mm", srep->series.step);
  cJSON *g = cJSON_AddObjectToObject(report, "geometry");
  cJSON_AddItemToObject(g, "dim", cJSON_CreateIntArray(srep->dim, 3));
  cJSON *mat = cJSON_AddArrayToObject(g, "ijk_to_lps");
  for (int a = 0; a < 4; a++) cJSON_AddItemToArray(mat, cJSON_CreateDoubleArray(srep->ijk_to_lps[a], 4));
  double sp[3];
  vol_spacing(srep->ijk_to_lps, sp);
  cJSON_AddItemToObject(g, "spacing_mm", cJSON_CreateDoubleArray(sp, 3));
  cJSON_AddStringToObject(g, "frame", "LPS");
  cJSON *sg = cJSON_AddObjectToObject(report, "segment");
  pipe_seg_json(sg, &srep->seg);
  if (meshing) {
    cJSON *mj = cJSON_AddObjectToObject(report, "mesh");
    pipe_mesh_json(mj, mrep);
    cJSON *q = cJSON_AddObjectToObject(mj, "quality");
    pipe_quality_json(q, &mrep->tetra.check);
    cJSON *c = cJSON_AddObjectToObject(mj, "cdt");
    pipe_tetra_json(c, &mrep->tetra);
  }
  cJSON *fj = cJSON_AddArrayToObject(report, "files");
  for (int i = 0; i < NOUT; i++) {
    if (i == 2 || (i < 2 && i >= nout)) continue; /* not the report itself; the volume always */
    cJSON *e = cJSON_CreateObject();
    cJSON_AddStringToObject(e, "kind", out_kinds[i]);
    cJSON_AddStringToObject(e, "name", out_names[i]);
    cJSON_AddNumberToObject(e, "size", (double)files[i].size);
    cJSON_AddStringToObject(e, "hash", files[i].hash);
    cJSON_AddItemToArray(fj, e);
  }
  cJSON_AddNumberToObject(r->timings, "total", clock_now() - t0);
  cJSON_AddItemReferenceToObject(report, "timings", r->timings);
  return report;
}

/* the result line: the job's seconds, degraded, each file written with its size and hash */
static void say_result(struct run *r, double t0, int degraded, int meshing, const struct wevent_file *files)
{
  struct wevent ev;
  ev_init(&ev, r, WEV_RESULT, NULL);
  ev.seconds = clock_now() - t0;
  ev.degraded = degraded;
  for (int i = 0; i < NOUT; i++) {
    if (i == 1 && !meshing) continue;
    struct wevent_file *wf = &ev.files[ev.nfiles++];
    snprintf(wf->kind, sizeof wf->kind, "%s", out_kinds[i]);
    snprintf(wf->name, sizeof wf->name, "%s", out_names[i]);
    wf->size = files[i].size;
    memcpy(wf->hash, files[i].hash, sizeof wf->hash);
  }
  emit(r, &ev, NULL);
}

/* the failure: one line on stderr, one error event (code, exit status, message) on stdout */
static void say_error(struct run *r, int rc, const char *err)
{
  struct wevent ev;
  fprintf(stderr, "tetrapacs-worker run: job %lld: %s (%s): %s\n", (long long)r->job, tp_errname(rc),
          r->stage && r->stage[0] ? r->stage : "start", err[0] ? err : tp_strerror(rc));
  ev_init(&ev, r, WEV_ERROR, r->stage && r->stage[0] ? r->stage : NULL);
  snprintf(ev.code, sizeof ev.code, "%s", tp_errname(rc));
  ev.exit_status = tp_err_exit(rc);
  snprintf(ev.message, sizeof ev.message, "%.*s", (int)sizeof ev.message - 1, err[0] ? err : tp_strerror(rc));
  emit(r, &ev, NULL);
}

/* into place: report.json out first and in last, so that it marks a complete result; the
 * directory synced before and after the renames */
static int publish(const struct jobspec *js, char *err, size_t errlen)
{
  int rc;
  char final[NOUT][PATH_MAX];
  for (int i = 0; i < NOUT; i++) snprintf(final[i], sizeof final[i], "%s/%s", js->output_dir, out_names[i]);
  if (unlink(final[2]) && errno != ENOENT) return tp_fail(err, errlen, TP_EIO, "%s: %s", final[2], strerror(errno));
  if ((rc = sync_dir(js->output_dir, err, errlen))) return rc;
  static const int order[NOUT] = {0, 1, 3, 2};
  for (int k = 0; k < NOUT; k++) { /* mask, mesh, volume, then report */
    int i = order[k];
    if (!tmp_live[i]) continue;
    if (rename(tmp_paths[i], final[i])) return tp_fail(err, errlen, TP_EIO, "rename to %s: %s", final[i], strerror(errno));
    tmp_live[i] = 0;
  }
  return sync_dir(js->output_dir, err, errlen);
}

int cmd_run(int argc, char **argv)
{
  pid_t parent = getppid();
  /* the server's death kills this process; the check after it closes the window in which the
   * parent died before the request was made (we would then be a child of init or a subreaper) */
  if (prctl(PR_SET_PDEATHSIG, SIGKILL) || getppid() != parent) {
    fprintf(stderr, "tetrapacs-worker run: the parent is gone\n");
    return tp_err_exit(TP_ECANCELED);
  }
  if (argc == 2 && (!strcmp(argv[1], "-h") || !strcmp(argv[1], "--help"))) {
    usage(stdout);
    return 0;
  }
  struct jobspec js;
  memset(&js, 0, sizeof js);
  struct run R = {0};
  struct pipe_segment_report *srep = calloc(1, sizeof *srep);
  struct pipe_mesh_report *mrep = calloc(1, sizeof *mrep);
  struct mask m = {0};
  struct tetmesh tm = {0};
  const char **inputs = NULL;
  cJSON *report = NULL;
  char *text = NULL, err[1024] = "";
  struct wevent ev;
  int rc = 0, nout = 0;
  struct wevent_file files[NOUT];
  memset(files, 0, sizeof files);
  double t0 = clock_now();
  R.stage = "";
  R.total_w = 1;
  if (argc != 2) {
    usage(stderr);
    rc = tp_fail(err, sizeof err, TP_EINVAL, "one argument expected: JOB.json");
    goto fail;
  }
  if (!srep || !mrep) {
    rc = tp_fail(err, sizeof err, TP_ENOMEM, "out of memory");
    goto fail;
  }
  if ((rc = read_spec(argv[1], &text, err, sizeof err))) goto fail;
  if ((rc = jobspec_parse(text, &js, err, sizeof err))) {
    R.job = spec_job_id(text); /* name the job on the error line if the spec gives one */
    goto fail;
  }
  R.js = &js;
  R.job = js.job_id;
  if (js.parent_pid > 0 && js.parent_pid != (long)getppid()) {
    rc = tp_fail(err, sizeof err, TP_ECANCELED, "parent_pid %ld is not this worker's parent (%ld)", js.parent_pid,
                 (long)getppid());
    goto fail;
  }
  /* limits first: nothing of the job runs outside them */
  if ((rc = apply_limits(&js, err, sizeof err))) goto fail;

  ev_init(&ev, &R, WEV_START, NULL);
  ev.pid = (long)getpid();
  snprintf(ev.version, sizeof ev.version, "%s", TP_VERSION);
  emit(&R, &ev, NULL);

  if ((rc = list_inputs(&js, &inputs, err, sizeof err))) goto fail;
  int meshing = (js.stages & JOBSPEC_STAGE_MESH) != 0;
  struct pipe_segment_opts so;
  pipe_segment_opts_default(&so);
  if ((rc = seg_opts_from(&js, &so.seg, err, sizeof err))) goto fail;
  so.inputs = inputs;
  so.ninputs = (int)js.nfiles;
  so.threads = js.threads;
  so.volume_path = tmp_paths[3];
  so.progress = (struct pipe_progress){on_progress, &R};
  struct pipe_mesh_opts mo;
  pipe_mesh_opts_default(&mo);
  pipe_mesh_opts_profile(so.seg.profile, &mo); /* the offline `mesh --profile P`'s */
  mesh_opts_from(&js, &mo);
  mo.progress = so.progress;

  R.seg = srep;
  R.mesh = mrep;
  R.timings = cJSON_CreateObject();
  R.total_w = 0;
  for (size_t i = 0; i < sizeof weights / sizeof weights[0]; i++)
    if (meshing || !weights[i].mesh) R.total_w += weights[i].w;

  if ((rc = prepare_outputs(&js, err, sizeof err))) goto fail;
  signal(SIGTERM, on_signal);
  signal(SIGINT, on_signal);

  tmp_live[3] = 1;
  if ((rc = pipe_segment(&so, &m, srep, err, sizeof err))) goto fail;
  if (srep->from_nifti || strcmp(srep->series.series_uid, js.series_uid)) {
    /* the files are not the series the server meant (or not DICOM at all): nothing is written */
    R.stage = "volume";
    rc = tp_fail(err, sizeof err, TP_EMISMATCH, "series_uid: the files hold series \"%s\", the spec names \"%s\"",
                 srep->series.series_uid, js.series_uid);
    goto fail;
  }
  /* the mask is written now and meshed as read back: its geometry as the file stores it (NIfTI
   * keeps the sform in float32), so that mesh.vtu is `tetrapacs-worker mesh mask.nii.gz`'s */
  R.stage = "write";
  tmp_live[0] = 1;
  char descrip[80];
  pipe_mask_descrip(&srep->seg, descrip);
  if ((rc = nii_write_mask(tmp_paths[0], &m, descrip, err, sizeof err))) goto fail;
  if (meshing) {
    mask_free(&m);
    if ((rc = nii_read_mask(tmp_paths[0], &m, err, sizeof err))) goto fail;
    if ((rc = pipe_mesh(&m, &mo, &tm, mrep, err, sizeof err))) goto fail;
  }

  /* write: every output under its temporary name, fsynced and hashed */
  on_progress(&R, "write", 0);
  if ((rc = seal(tmp_paths[0], &files[0], err, sizeof err)) || (rc = seal(tmp_paths[3], &files[3], err, sizeof err)))
    goto fail;
  nout = 1;
  if (meshing) {
    tmp_live[1] = 1;
    if ((rc = pipe_write_vtu(tmp_paths[1], &tm, err, sizeof err)) || (rc = seal(tmp_paths[1], &files[1], err, sizeof err)))
      goto fail;
    nout = 2;
  }
  int degraded = meshing && mrep->tetra.degraded;
  if (!(report = job_report(&R, &so, &mo, meshing, files, nout, t0))) {
    rc = tp_fail(err, sizeof err, TP_ENOMEM, "out of memory");
    goto fail;
  }
  tmp_live[2] = 1;
  if ((rc = write_report(tmp_paths[2], report, err, sizeof err)) || (rc = seal(tmp_paths[2], &files[2], err, sizeof err)))
    goto fail;
  if ((rc = publish(&js, err, sizeof err))) goto fail;
  on_progress(&R, "write", 1);

  say_result(&R, t0, degraded, meshing, files);
  goto done;
fail:
  remove_temps();
  say_error(&R, rc, err);
done:
  cJSON_Delete(report);
  cJSON_Delete(R.timings);
  for (size_t i = 0; inputs && i < js.nfiles; i++) free((void *)inputs[i]);
  free(inputs);
  tetmesh_free(&tm);
  mask_free(&m);
  free(srep);
  free(mrep);
  free(text);
  jobspec_free(&js);
  return tp_err_exit(rc);
}
