/* pipe: volume, segment, tetra and mesh as functions over options and reports (pipe.h). The
 * sequences are the ones the offline commands always ran; they moved here unchanged so that the
 * commands and `run` share them (the same masks and the same meshes, byte for byte).
 *
 * DESIGN: each function times its stages with clock_now, fills the report stage by stage and
 * tells the progress callback at each stage's start and end. mesh hands its surface to tetra,
 * the one tail from a surface to a checked, written mesh (cdt -> region labels -> tetmesh_check
 * and the volume against the surface's -> VTU). A quality fallback of cdt (cdt_stats.
 * quality_fallback) is copied to report.degraded with its reason, and so (for mesh, quality_bar)
 * are dihedral angles outside the quality bar: the callers print it. */
#include "pipe.h"

#include <cjson/cJSON.h>
#include <float.h>
#include <malloc.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "clock.h"
#include "mc.h"
#include "nii.h"
#include "surfio.h"
#include "tp_err.h"
#include "vtu.h"

static void tell(const struct pipe_progress *p, const char *stage, double f)
{
  if (p && p->fn) p->fn(p->ctx, stage, f);
}

/* A stage's own progress (LBF iterations, remeshing passes) as that stage's fraction, below 1:
 * 1 is said once the stage's report is filled. */
struct within {
  const struct pipe_progress *p;
  const char *stage;
};

static void tell_within(void *ctx, double f)
{
  const struct within *w = ctx;
  if (f > 0 && f < 1) tell(w->p, w->stage, f);
}

/* ---- volume ---- */

void pipe_volume_opts_default(struct pipe_volume_opts *o)
{
  memset(o, 0, sizeof *o);
  series_opts_default(&o->series);
  prep_opts_default(&o->prep);
}

/* The streaming sink: planes straight into the NIfTI writer. */
struct stream_out {
  const char *path;
  int dtype;
  struct nii_writer *w;
  size_t plane;
  int nofit; /* int16 refused a plane: start again as float32 */
  struct pipe_volume_report *r; /* gets the volume's dim and geometry */
};

static int stream_begin(void *ctx, const int dim[4], const double m[4][4], char *err, size_t errlen)
{
  struct stream_out *s = ctx;
  s->plane = (size_t)dim[0] * (size_t)dim[1];
  memcpy(s->r->dim, dim, sizeof s->r->dim);
  vol_mat_copy(s->r->ijk_to_lps, m);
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

/* Loads and writes without holding the volume; rep as series_load fills it. The datatype rule is
 * the whole-volume one (int16 when every value is an integer in range, else float32): the stream
 * is written as int16 until a plane does not fit, and then started again as float32 (every plane
 * of such a series is fractional in practice, so the first one tells). */
static int stream_volume(const struct pipe_volume_opts *po, struct pipe_volume_report *r, char *err,
                         size_t errlen)
{
  struct series_opts o = po->series;
  struct stream_out s = {po->out_path, NII_INT16, NULL, 0, 0, r};
  struct series_sink sink = {stream_begin, stream_plane, &s};
  struct volume none;
  o.sink = &sink;
  int rc = series_load(po->inputs, po->ninputs, &o, &none, &r->series, err, errlen);
  if (rc && s.nofit) {
    nii_writer_abort(s.w);
    s = (struct stream_out){po->out_path, NII_FLOAT32, NULL, 0, 0, r};
    err[0] = 0;
    rc = series_load(po->inputs, po->ninputs, &o, &none, &r->series, err, errlen);
  }
  if (rc) {
    nii_writer_abort(s.w);
    return rc;
  }
  r->dtype = s.dtype;
  return s.w ? nii_writer_close(s.w, err, errlen) : 0;
}

int pipe_volume(const struct pipe_volume_opts *o, struct volume *out, struct pipe_volume_report *r,
                char *err, size_t errlen)
{
  struct volume v = {0};
  const struct prep_opts *p = &o->prep;
  int rc;
  double t0 = clock_now();
  memset(r, 0, sizeof *r);
  r->prep_used = *p;
  tell(&o->progress, "volume", 0);
  if (o->stream && o->out_path && !p->window && p->spacing == 0 && !p->zmedian && !p->mean && !p->equalize &&
      !o->dicom_window) {
    r->streamed = 1;
    if ((rc = stream_volume(o, r, err, errlen))) goto fail;
    r->seconds = clock_now() - t0;
    tell(&o->progress, "volume", 1);
    return 0;
  }
  if ((rc = series_load(o->inputs, o->ninputs, &o->series, &v, &r->series, err, errlen))) goto fail;
  struct prep_opts po = *p;
  if (o->dicom_window) {
    if (!r->series.has_window) {
      rc = tp_fail(err, errlen, TP_EMISSING, "--window dicom: the series has no WindowCenter/Width");
      goto fail;
    }
    po.level = r->series.window_center;
    po.width = r->series.window_width;
  }
  r->prep_used = po;
  if ((rc = prep_run(&v, &po, &r->prep, err, errlen))) goto fail;
  memcpy(r->dim, v.dim, sizeof r->dim);
  vol_mat_copy(r->ijk_to_lps, v.ijk_to_lps);
  if (o->out_path) {
    r->dtype = nii_fits_int16(&v) ? NII_INT16 : NII_FLOAT32;
    if ((rc = nii_write_volume(o->out_path, &v, r->dtype, err, errlen))) goto fail;
  }
  r->seconds = clock_now() - t0;
  tell(&o->progress, "volume", 1);
  if (out) *out = v;
  else vol_free(&v);
  return 0;
fail:
  vol_free(&v);
  return rc;
}

/* ---- segment ---- */

void pipe_segment_opts_default(struct pipe_segment_opts *o)
{
  memset(o, 0, sizeof *o);
  seg_opts_default(&o->seg);
}

static int has_suffix(const char *s, const char *suf)
{
  size_t a = strlen(s), b = strlen(suf);
  return a >= b && !strcmp(s + a - b, suf);
}

static int is_nifti(const char *p)
{
  struct stat st;
  return (has_suffix(p, ".nii") || has_suffix(p, ".nii.gz")) && !stat(p, &st) && S_ISREG(st.st_mode);
}

int pipe_segment(const struct pipe_segment_opts *o, struct mask *out, struct pipe_segment_report *r,
                 char *err, size_t errlen)
{
  struct volume img = {0};
  struct mask m = {0};
  struct seg_opts so = o->seg;
  int rc;
  memset(r, 0, sizeof *r);
  double t0 = clock_now();
  tell(&o->progress, "volume", 0);
  if (o->ninputs == 1 && is_nifti(o->inputs[0])) {
    r->from_nifti = 1;
    rc = nii_read_volume(o->inputs[0], &img, err, errlen);
  } else {
    struct series_opts sr;
    series_opts_default(&sr);
    sr.threads = o->threads > 0 ? o->threads : 0;
    sr.series_uid = o->series_uid;
    rc = series_load(o->inputs, o->ninputs, &sr, &img, &r->series, err, errlen);
  }
  if (!rc && img.dim[3] > 1) rc = tp_fail(err, errlen, TP_EINVAL, "4-D input: one 3-D volume is required");
  if (rc) goto fail;
  memcpy(r->dim, img.dim, sizeof r->dim);
  vol_mat_copy(r->ijk_to_lps, img.ijk_to_lps);
  /* the volume as loaded, before the profile's preprocessing: what a viewer shows under the mask */
  if (o->volume_path &&
      (rc = nii_write_volume(o->volume_path, &img, nii_fits_int16(&img) ? NII_INT16 : NII_FLOAT32, err, errlen)))
    goto fail;
  double t1 = clock_now();
  r->t_volume = t1 - t0;
  tell(&o->progress, "volume", 1);
  tell(&o->progress, "segment", 0);
  if (o->threads > 0 && so.lbf.nthreads <= 0) so.lbf.nthreads = o->threads;
  struct within ws = {&o->progress, "segment"};
  if (o->progress.fn) {
    so.lbf.progress = tell_within;
    so.lbf.progress_ctx = &ws;
  }
  if ((rc = seg_run(&img, &so, &m, &r->seg, err, errlen))) goto fail;
  vol_free(&img); /* the mask is all that is left to write */
  double t2 = clock_now();
  r->t_segment = t2 - t1;
  tell(&o->progress, "segment", 1);
  if (o->out_path) {
    tell(&o->progress, "write", 0);
    char descrip[80];
    pipe_mask_descrip(&r->seg, descrip);
    if ((rc = nii_write_mask(o->out_path, &m, descrip, err, errlen))) goto fail;
    r->t_write = clock_now() - t2;
    tell(&o->progress, "write", 1);
  }
  if (out) *out = m;
  else mask_free(&m);
  return 0;
fail:
  mask_free(&m);
  vol_free(&img);
  return rc;
}

/* ---- tetra ---- */

void pipe_tetra_opts_default(struct pipe_tetra_opts *o)
{
  memset(o, 0, sizeof *o);
  cdt_opts_default(&o->cdt);
  o->orient = 1;
}

int pipe_write_vtu(const char *path, const struct tetmesh *m, char *err, size_t errlen)
{
  double *mind = malloc((size_t)(m->nt ? m->nt : 1) * sizeof *mind);
  if (!mind) return tp_fail(err, errlen, TP_ENOMEM, "out of memory");
  tetmesh_min_dihedrals(m, mind);
  int rc = vtu_write(path, m, mind, err, errlen);
  free(mind);
  return rc;
}

int pipe_quality_bar(double min_dih, double max_dih, char *reason, size_t len, int *below_floor)
{
  int low = !(min_dih >= PIPE_BAR_MIN_DIHEDRAL), high = !(max_dih <= PIPE_BAR_MAX_DIHEDRAL);
  if (below_floor) *below_floor = !(min_dih >= PIPE_FLOOR_MIN_DIHEDRAL);
  if (!low && !high) return 0;
  if (reason)
    snprintf(reason, len, "dihedral angles %.2f..%.2f degrees leave the quality bar [%g, %g]%s", min_dih, max_dih,
             PIPE_BAR_MIN_DIHEDRAL, PIPE_BAR_MAX_DIHEDRAL,
             !(min_dih >= PIPE_FLOOR_MIN_DIHEDRAL) ? " (the smallest below the 15-degree floor)" : "");
  return 1;
}

int pipe_tetra(struct surface *s, const struct pipe_tetra_opts *o, struct tetmesh *out,
               struct pipe_tetra_report *r, char *err, size_t errlen)
{
  struct tetmesh tm = {0};
  int rc;
  memset(r, 0, sizeof *r);
  double t0 = clock_now();
  if (o->orient) {
    tell(&o->progress, "surface", 0);
    if ((rc = surf_orient_outward(s, &r->flipped, err, errlen))) goto fail;
    malloc_trim(0); /* the surface check's freed working memory back to the system */
    r->t_orient = clock_now() - t0;
    tell(&o->progress, "surface", 1);
  }
  double t1 = clock_now();
  tell(&o->progress, "tetrahedra", 0);
  if ((rc = cdt_mesh_surface(s, &o->cdt, &tm, &r->cdt, err, errlen))) goto fail;
  for (int t = 0; o->region > 0 && t < tm.nt && tm.region; t++) tm.region[t] = o->region;
  if (o->regions && tm.region) {
    double inv[4][4];
    if (vol_mat_invert(inv, o->regions->ijk_to_lps)) {
      rc = tp_fail(err, errlen, TP_EINVAL, "region grid: singular geometry");
      goto fail;
    }
    if ((rc = tetmesh_regions(&tm, o->regions->data, o->regions->dim, inv, NULL))) {
      tp_fail(err, errlen, rc, "region labels: out of memory");
      goto fail;
    }
  }
  r->vertices = tm.nv;
  r->tets = tm.nt;
  if (r->cdt.quality_fallback) {
    r->degraded = 1;
    snprintf(r->reason, sizeof r->reason, "quality stage failed (%s); the mesh is the constrained Delaunay "
             "mesh without refinement and sliver removal", r->cdt.quality_error);
  }
  double t2 = clock_now();
  r->t_tetra = t2 - t1;
  tell(&o->progress, "tetrahedra", 1);
  if (o->check) {
    tell(&o->progress, "check", 0);
    if ((rc = tetmesh_check(&tm, &r->check, err, errlen))) goto fail;
    r->surface_volume = surf_volume(s);
    double sv = r->surface_volume;
    if (!(fabs(r->check.volume - sv) <= 1e-9 * fabs(sv))) {
      rc = tp_fail(err, errlen, TP_EMESH, "mesh volume %.17g differs from the surface's %.17g", r->check.volume,
                   sv);
      goto fail;
    }
    r->checked = 1;
    const char *why = r->bar_reason;
    if (o->quality_bar && (r->below_bar = pipe_quality_bar(r->check.min_dihedral, r->check.max_dihedral, r->bar_reason,
                                                           sizeof r->bar_reason, &r->below_floor))) {
      size_t n = strlen(r->reason);
      snprintf(r->reason + n, sizeof r->reason - n, "%s%s", n ? "; " : "", why);
      r->degraded = 1;
    }
    r->t_check = clock_now() - t2;
    tell(&o->progress, "check", 1);
  }
  if (o->out_path) {
    double t3 = clock_now();
    tell(&o->progress, "write", 0);
    if ((rc = pipe_write_vtu(o->out_path, &tm, err, errlen))) goto fail;
    r->t_write = clock_now() - t3;
    tell(&o->progress, "write", 1);
  }
  if (out) *out = tm;
  else tetmesh_free(&tm);
  return 0;
fail:
  tetmesh_free(&tm);
  return rc;
}

/* ---- mesh ---- */

/* The first attempt's progress, its check's end held back while that mesh leaves the bar and a
 * retry remains: the end (its figures, its degraded warning) is told once with the mesh kept. */
struct defer_check {
  const struct pipe_progress *up;
  const struct pipe_mesh_report *r;
  int defer, deferred;
};

static void defer_tell(void *ctx, const char *stage, double f)
{
  struct defer_check *d = ctx;
  if (d->defer && f >= 1 && !strcmp(stage, "check") && d->r->tetra.degraded) {
    d->deferred = 1;
    return;
  }
  tell(d->up, stage, f);
}

/* A retry (a remeshing and a mesh again, minutes on a brain) as the check stage's fraction: try k
 * of n spans [k/n, (k+1)/n), its remeshing passes the first half, its tetrahedra from the middle.
 * One line at the retry's start alone is not enough: the text mode prints at most one line a
 * second and drops that line when it falls in the same second as the check's start. */
struct retry_tell {
  const struct pipe_progress *up;
  int k, tries;
};

static void retry_remesh(void *ctx, double f)
{
  const struct retry_tell *t = ctx;
  if (f > 0 && f < 1) tell(t->up, "check", (t->k + 0.5 * f) / t->tries);
}

static void retry_stage(void *ctx, const char *stage, double f)
{
  const struct retry_tell *t = ctx;
  if (f <= 0 && !strcmp(stage, "tetrahedra")) tell(t->up, "check", (t->k + 0.5) / t->tries);
}

void pipe_mesh_opts_default(struct pipe_mesh_opts *o)
{
  memset(o, 0, sizeof *o);
  o->edge_mm = -1;
  cdt_opts_default(&o->cdt);
  clean_opts_profile(SEG_GENERIC, &o->clean);
}

void pipe_mesh_opts_profile(enum seg_profile p, struct pipe_mesh_opts *o)
{
  clean_opts_profile(p, &o->clean);
  o->reshape = p == SEG_CT_ORGAN;
}

int pipe_mesh(const struct mask *m, const struct pipe_mesh_opts *o, struct tetmesh *out,
              struct pipe_mesh_report *r, char *err, size_t errlen)
{
  struct surface mc = {0}, rs = {0};
  struct surface *s = &mc;
  struct mask cm = {0};
  struct tetmesh best = {0};
  const struct mask *src = m;
  int rc, label = o->label;
  memset(r, 0, sizeof *r);
  r->label = o->label;
  vol_spacing(m->ijk_to_lps, r->voxel_mm);
  double vox = fmin(r->voxel_mm[0], fmin(r->voxel_mm[1], r->voxel_mm[2]));
  r->edge_mm = o->edge_mm < 0 ? 2 * vox : o->edge_mm;
  double t0 = clock_now();
  tell(&o->progress, "surface", 0);
  if (o->clean.enabled) {
    if ((rc = clean_mask(m, o->label, &o->clean, &cm, &r->clean, err, errlen))) goto fail;
    src = &cm;
    label = 0;
  }
  if ((rc = mc_extract(src, label, &mc, err, errlen))) goto fail;
  if ((rc = surf_check(&mc, &r->surface, err, errlen))) goto fail;
  r->mc_triangles = mc.nt;
  double t1 = clock_now();
  r->t_surface = t1 - t0;
  tell(&o->progress, "surface", 1);
  struct pipe_tetra_opts to;
  pipe_tetra_opts_default(&to);
  to.cdt = o->cdt;
  to.orient = 0; /* surf_check above: marching tetrahedra's surface faces outward by construction */
  to.check = 1;
  to.quality_bar = 1;
  to.region = o->clean.enabled ? 0 : o->label ? o->label : 1;
  to.regions = o->clean.enabled ? &cm : NULL;
  static const double retry[] = PIPE_EDGE_RETRY;
  /* retried only when the quality stage aims at the bar (without it, or without sliver
   * elimination, a shorter edge cannot bring the angles in) */
  int aims = o->cdt.quality && o->cdt.min_dihedral > 0;
  int tries = o->edge_mm < 0 && aims ? 1 + (int)(sizeof retry / sizeof retry[0]) : 1;
  struct defer_check dc = {&o->progress, r, tries > 1, 0};
  struct pipe_progress none = {0};
  double best_q = -HUGE_VAL, best_edge = r->edge_mm, best_t_remesh = 0;
  struct surf_report mc_sr = r->surface, best_sr = r->surface;
  struct remesh_stats best_rs = {0};
  struct pipe_tetra_report best_tr = {0};
  for (int k = 0; k < tries; k++) {
    /* the first attempt tells its stages; the retries are silent, the check's end told once the
     * mesh is kept (below) */
    const struct pipe_progress *pg = k == 0 ? &o->progress : &none;
    double edge = k == 0 ? r->edge_mm : retry[k - 1] * vox;
    /* a retry is long work (a remeshing and a mesh again): the check stage's fraction says how
     * far the tries are, so a client sees it move */
    struct retry_tell rt = {&o->progress, k, tries};
    int told = k > 0 && dc.deferred && o->progress.fn;
    if (told) tell(&o->progress, "check", (double)k / tries);
    double t2 = clock_now();
    struct surface ks = {0};
    const struct surface *ms = &mc;
    r->edge_mm = edge;
    r->surface = mc_sr;
    memset(&r->remesh, 0, sizeof r->remesh);
    if (edge > 0) {
      tell(pg, "remesh", 0);
      struct remesh_opts ro;
      remesh_opts_default(&ro);
      ro.edge = edge;
      ro.max_dist = 0.45 * vox;
      if (k == 0 && o->reshape) { /* the first surface only: the retries' edges were worked out
                                   * with the plain cleanup (docs/algorithms.md) */
        ro.min_fold = PIPE_RESHAPE_FOLD;
        ro.reshape = 1;
      }
      struct within wr = {pg, "remesh"};
      if (pg->fn) {
        ro.progress = tell_within;
        ro.progress_ctx = &wr;
      } else if (told) {
        ro.progress = retry_remesh;
        ro.progress_ctx = &rt;
      }
      if ((rc = remesh_surface(&mc, &ro, &ks, &r->remesh, err, errlen)) ||
          (rc = surf_check(&ks, &r->surface, err, errlen))) {
        surface_free(&ks);
        goto fail;
      }
      ms = &ks;
      r->t_remesh = clock_now() - t2;
      tell(pg, "remesh", 1);
    }
    double t_remesh = clock_now() - t2;
    struct tetmesh tm = {0};
    to.progress = k == 0 && pg->fn ? (struct pipe_progress){defer_tell, &dc}
                  : told        ? (struct pipe_progress){retry_stage, &rt}
                                : none;
    dc.defer = k + 1 < tries; /* a mesh outside the bar is retried: its check's end waits */
    rc = pipe_tetra((struct surface *)ms, &to, &tm, &r->tetra, err, errlen); /* orient 0: ms kept */
    if (rc) {
      /* the surface the mesher failed on, as without retries (its write's own error is dropped:
       * the mesher's is the one to report) */
      char e2[8];
      if (k == 0 && o->surface_out) surfio_write(o->surface_out, ms, e2, sizeof e2);
      if (ms == &ks) surface_free(&ks);
      if (k > 0) { /* a retry's failure: the mesh kept so far stands */
        rc = 0;
        break;
      }
      goto fail;
    }
    double q = fmin(r->tetra.check.min_dihedral, 0.75 * (180 - r->tetra.check.max_dihedral));
    if (k == 0 || q > best_q) {
      tetmesh_free(&best);
      surface_free(&rs);
      best = tm;
      if (ms == &ks) rs = ks;
      s = ms == &ks ? &rs : &mc;
      best_q = q;
      best_edge = edge;
      best_sr = r->surface;
      best_rs = r->remesh;
      best_tr = r->tetra;
      best_t_remesh = t_remesh;
    } else {
      tetmesh_free(&tm);
      if (ms == &ks) surface_free(&ks);
    }
    r->edge_tries = k + 1;
    if (!r->tetra.degraded) break;
  }
  r->edge_mm = best_edge;
  r->surface = best_sr;
  r->remesh = best_rs;
  r->tetra = best_tr;
  r->t_remesh = best_t_remesh;
  if (dc.deferred) tell(&o->progress, "check", 1);
  if (o->surface_out && (rc = surfio_write(o->surface_out, s, err, errlen))) goto fail;
  if (o->out_path) {
    double t3 = clock_now();
    tell(&o->progress, "write", 0);
    if ((rc = pipe_write_vtu(o->out_path, &best, err, errlen))) goto fail;
    r->tetra.t_write = clock_now() - t3;
    tell(&o->progress, "write", 1);
  }
  {
    uint8_t seen[256] = {0};
    for (int t = 0; t < best.nt; t++) seen[best.region[t] & 255] = 1;
    for (int l = 0; l < 256; l++) r->regions += seen[l];
  }
  if (out) {
    *out = best;
    memset(&best, 0, sizeof best);
  }
fail:
  tetmesh_free(&best);
  mask_free(&cm);
  surface_free(&rs);
  surface_free(&mc);
  return rc;
}

/* ---- JSON ---- */

static cJSON *long_array(const long *v, int n)
{
  cJSON *a = cJSON_CreateArray();
  for (int i = 0; a && i < n; i++) cJSON_AddItemToArray(a, cJSON_CreateNumber((double)v[i]));
  return a;
}

void pipe_mask_descrip(const struct seg_report *r, char out[80])
{
  snprintf(out, 80, "tetrapacs profile=%s method=%s", r->profile ? r->profile : "",
           r->method ? r->method : "");
}

int pipe_mask_profile(const char *descrip, enum seg_profile *p)
{
  static const char tag[] = "tetrapacs profile=";
  if (strncmp(descrip, tag, sizeof tag - 1)) return TP_EPROFILE;
  char name[32];
  size_t n = strcspn(descrip + sizeof tag - 1, " ");
  if (n == 0 || n >= sizeof name) return TP_EPROFILE;
  memcpy(name, descrip + sizeof tag - 1, n);
  name[n] = 0;
  return seg_parse_profile(name, p);
}

int pipe_seg_json(cJSON *o, const struct seg_report *r)
{
  cJSON_AddStringToObject(o, "profile", r->profile ? r->profile : "");
  cJSON_AddStringToObject(o, "method", r->method ? r->method : "");
  int lo[3], hi[3];
  memcpy(lo, r->crop_lo, sizeof lo);
  memcpy(hi, r->crop_hi, sizeof hi);
  cJSON_AddItemToObject(o, "crop_lo", cJSON_CreateIntArray(lo, 3));
  cJSON_AddItemToObject(o, "crop_hi", cJSON_CreateIntArray(hi, 3));
  cJSON_AddNumberToObject(o, "domain_voxels", (double)r->domain_voxels);
  if (r->lbf_ran) {
    cJSON *l = cJSON_AddObjectToObject(o, "lbf");
    cJSON_AddNumberToObject(l, "iterations", r->lbf.iterations);
    cJSON_AddBoolToObject(l, "converged", r->lbf.converged);
    cJSON_AddNumberToObject(l, "window_dice", r->lbf.window_dice);
    cJSON_AddNumberToObject(l, "tau0", r->lbf.tau0);
    cJSON_AddBoolToObject(l, "tau_lowered", r->lbf.tau_lowered);
    cJSON_AddNumberToObject(l, "nu", r->lbf.nu);
    if (r->lbf.noise_sd > 0) cJSON_AddNumberToObject(l, "noise_sd", r->lbf.noise_sd);
    cJSON_AddNumberToObject(l, "seconds", r->lbf.seconds);
    cJSON_AddNumberToObject(l, "seconds_per_iteration", r->lbf.iterations ? r->lbf.seconds / r->lbf.iterations : 0);
    cJSON_AddNumberToObject(l, "last_window_changes", (double)r->lbf.last_changes);
    cJSON_AddNumberToObject(l, "band_voxels", (double)r->lbf.band_voxels);
    cJSON_AddNumberToObject(l, "seconds_box", r->lbf.t_box);
    cJSON_AddNumberToObject(l, "seconds_fit", r->lbf.t_fit);
    cJSON_AddNumberToObject(l, "seconds_step", r->lbf.t_step);
    cJSON *ch = cJSON_AddArrayToObject(l, "changes");
    for (int i = 0; i < r->lbf.iterations && i < LBF_HIST; i++)
      cJSON_AddItemToArray(ch, cJSON_CreateNumber((double)r->lbf.changes[i]));
  }
  cJSON_AddNumberToObject(o, "init_seconds", r->init_seconds);
  cJSON_AddNumberToObject(o, "seconds", r->total_seconds);
  if (r->nclusters) {
    double c[8];
    memcpy(c, r->centres, sizeof c);
    cJSON_AddItemToObject(o, "centres", cJSON_CreateDoubleArray(c, r->nclusters));
  }
  if (r->aco_ran) { /* docs/worker.md, segment's report */
    const struct aco_result *a = &r->aco;
    cJSON *q = cJSON_AddObjectToObject(o, "aco");
    cJSON_AddNumberToObject(q, "iterations", a->iterations);
    cJSON_AddBoolToObject(q, "converged", a->converged);
    cJSON_AddNumberToObject(q, "groups", (double)a->groups);
    cJSON_AddNumberToObject(q, "radius", a->radius);
    cJSON_AddNumberToObject(q, "noise_sd", a->noise_sd);
    cJSON_AddNumberToObject(q, "window_h", a->window_h);
    cJSON_AddNumberToObject(q, "walk_steps", a->walk_steps);
    cJSON_AddNumberToObject(q, "ants", (double)a->ants);
  }
  if (r->mrf_ran) {
    const struct mrf_result *m = &r->mrf;
    cJSON *q = cJSON_AddObjectToObject(o, "mrf");
    double sd[8];
    int bg[3];
    memcpy(sd, m->sd, sizeof sd);
    memcpy(bg, m->bias_grid, sizeof bg);
    cJSON_AddNumberToObject(q, "iterations", m->iterations);
    cJSON_AddNumberToObject(q, "sweeps", m->sweeps);
    cJSON_AddBoolToObject(q, "converged", m->converged);
    cJSON_AddNumberToObject(q, "changed", m->changed);
    cJSON_AddItemToObject(q, "sd", cJSON_CreateDoubleArray(sd, m->k));
    cJSON_AddNumberToObject(q, "bias_fwhm_mm", m->bias_fwhm_mm);
    cJSON_AddItemToObject(q, "bias_grid", cJSON_CreateIntArray(bg, 3));
    cJSON_AddNumberToObject(q, "bias_min", m->bias_min);
    cJSON_AddNumberToObject(q, "bias_max", m->bias_max);
  }
  if (r->lbf_start) { /* mr-brain's LBF start and its rule (seg.c) */
    cJSON *q = cJSON_AddObjectToObject(o, "lbf_start");
    cJSON_AddStringToObject(q, "method", r->lbf_start);
    cJSON_AddNumberToObject(q, "noise_sd", r->start_noise_sd);
    cJSON_AddNumberToObject(q, "separation", r->start_separation);
    cJSON_AddNumberToObject(q, "noise_error", r->start_noise_error);
  }
  if (r->flicm_ran) {
    cJSON *q = cJSON_AddObjectToObject(o, "flicm");
    cJSON_AddNumberToObject(q, "iterations", r->flicm.iterations);
    cJSON_AddBoolToObject(q, "converged", r->flicm.converged);
  }
  if (r->thresholds[0] != 0 || r->thresholds[1] != 0) { /* a threshold ran; one threshold: t[1] = DBL_MAX */
    cJSON *t = cJSON_AddArrayToObject(o, "thresholds");
    for (int i = 0; i < 2; i++)
      if (r->thresholds[i] < DBL_MAX) cJSON_AddItemToArray(t, cJSON_CreateNumber(r->thresholds[i]));
  }
  if (r->fuzzy_abc[2] > r->fuzzy_abc[0]) { /* fwe, cheng: the membership parameters (thr.h) */
    cJSON *f = cJSON_AddObjectToObject(o, "fuzzy");
    cJSON_AddNumberToObject(f, "a", r->fuzzy_abc[0]);
    cJSON_AddNumberToObject(f, "b", r->fuzzy_abc[1]);
    cJSON_AddNumberToObject(f, "c", r->fuzzy_abc[2]);
  }
  int sv[3];
  memcpy(sv, r->seed_voxel, sizeof sv);
  cJSON_AddItemToObject(o, "seed_voxel", cJSON_CreateIntArray(sv, 3));
  if (r->seed_retry[0]) {
    cJSON_AddNumberToObject(o, "seed_moved_mm", r->seed_moved_mm);
    cJSON_AddStringToObject(o, "seed_retry", r->seed_retry);
  }
  cJSON_AddNumberToObject(o, "components_removed", r->components_removed);
  if (r->organ_ran) {
    const struct organ_stats *g = &r->organ;
    cJSON *q = cJSON_AddObjectToObject(o, "organ");
    int av[3];
    memcpy(av, g->anchor, sizeof av);
    cJSON_AddNumberToObject(q, "seed_depth_mm", g->seed_depth_mm);
    cJSON_AddItemToObject(q, "anchor_voxel", cJSON_CreateIntArray(av, 3));
    cJSON_AddNumberToObject(q, "anchor_depth_mm", g->anchor_depth_mm);
    cJSON_AddNumberToObject(q, "grown_voxels", (double)g->grown_voxels);
    cJSON_AddBoolToObject(q, "adapted", g->adapted);
    cJSON_AddNumberToObject(q, "given_back_voxels", (double)g->given_back);
    cJSON_AddNumberToObject(q, "readmitted_voxels", (double)g->readmitted);
    cJSON_AddBoolToObject(q, "trend_inside", g->trend_inside);
    cJSON_AddNumberToObject(q, "opened_voxels", (double)g->opened_voxels);
    cJSON_AddNumberToObject(q, "open_mm", g->open_mm);
    cJSON_AddNumberToObject(q, "leak_drop", g->leak_drop);
    cJSON_AddNumberToObject(q, "radii_scanned", g->nscan);
    cJSON_AddNumberToObject(q, "lbf_removed", (double)g->lbf_removed);
    cJSON_AddNumberToObject(q, "pv_restored", (double)g->pv_restored);
    cJSON_AddNumberToObject(q, "pv_added", (double)g->pv_added);
  }
  cJSON *lv = cJSON_AddArrayToObject(o, "label_voxels");
  for (int i = 0; i < 4; i++) cJSON_AddItemToArray(lv, cJSON_CreateNumber((double)r->label_voxels[i]));
  if (r->warning[0]) cJSON_AddStringToObject(o, "warning", r->warning);
  return 0;
}

static void add_degraded(cJSON *o, int degraded, const char *reason)
{
  cJSON_AddBoolToObject(o, "degraded", degraded);
  if (degraded) cJSON_AddStringToObject(o, "degraded_reason", reason);
}

int pipe_mesh_json(cJSON *o, const struct pipe_mesh_report *r)
{
  const struct pipe_tetra_report *t = &r->tetra;
  cJSON_AddNumberToObject(o, "label", r->label);
  cJSON_AddItemToObject(o, "voxel_mm", cJSON_CreateDoubleArray(r->voxel_mm, 3));
  cJSON_AddNumberToObject(o, "mc_triangles", r->mc_triangles);
  cJSON_AddNumberToObject(o, "surface_triangles", r->surface.nt);
  cJSON_AddNumberToObject(o, "surface_vertices", r->surface.nv);
  cJSON_AddNumberToObject(o, "components", r->surface.components);
  cJSON_AddNumberToObject(o, "genus", r->surface.genus);
  cJSON_AddNumberToObject(o, "regions", r->regions);
  const struct clean_report *c = &r->clean;
  cJSON *cl = cJSON_AddObjectToObject(o, "clean");
  cJSON_AddBoolToObject(cl, "ran", c->ran);
  if (c->ran) {
    cJSON_AddNumberToObject(cl, "min_component_mm3", c->used.min_component_mm3);
    cJSON_AddBoolToObject(cl, "fill_cavities", c->used.fill_cavities);
    cJSON_AddNumberToObject(cl, "close_mm", c->used.close_mm);
    cJSON_AddNumberToObject(cl, "open_mm", c->used.open_mm);
    cJSON_AddNumberToObject(cl, "max_piece_mm3", c->used.max_piece_mm3);
    cJSON_AddNumberToObject(cl, "components_before", c->components_before);
    cJSON_AddNumberToObject(cl, "components_after", c->components_after);
    cJSON_AddNumberToObject(cl, "genus_before", c->genus_before);
    cJSON_AddNumberToObject(cl, "genus_after", c->genus_after);
    cJSON_AddNumberToObject(cl, "cavities_before", c->cavities_before);
    cJSON_AddNumberToObject(cl, "cavities_after", c->cavities_after);
    cJSON_AddNumberToObject(cl, "voxels_before", (double)c->voxels_before);
    cJSON_AddNumberToObject(cl, "voxels_after", (double)c->voxels_after);
    cJSON_AddNumberToObject(cl, "small_removed", c->small_removed);
    cJSON_AddNumberToObject(cl, "small_voxels", (double)c->small_voxels);
    cJSON_AddNumberToObject(cl, "cavity_voxels", (double)c->cavity_voxels);
    cJSON_AddNumberToObject(cl, "closed_pieces", c->closed_pieces);
    cJSON_AddNumberToObject(cl, "closed_voxels", (double)c->closed_voxels);
    cJSON_AddNumberToObject(cl, "opened_pieces", c->opened_pieces);
    cJSON_AddNumberToObject(cl, "opened_voxels", (double)c->opened_voxels);
    cJSON_AddNumberToObject(cl, "regions", c->regions);
    cJSON_AddNumberToObject(cl, "regions_merged", c->regions_merged);
    cJSON_AddNumberToObject(cl, "seconds", c->seconds);
  }
  cJSON_AddNumberToObject(o, "edge_mm", r->edge_mm);
  cJSON_AddNumberToObject(o, "edge_tries", r->edge_tries);
  cJSON *m = cJSON_AddObjectToObject(o, "remesh");
  cJSON_AddNumberToObject(m, "splits", (double)r->remesh.splits);
  cJSON_AddNumberToObject(m, "collapses", (double)r->remesh.collapses);
  cJSON_AddNumberToObject(m, "flips", (double)r->remesh.flips);
  cJSON_AddNumberToObject(m, "moves", (double)r->remesh.moves);
  cJSON_AddNumberToObject(m, "refused", (double)r->remesh.refused);
  cJSON_AddNumberToObject(m, "min_angle", r->remesh.min_angle);
  cJSON_AddNumberToObject(m, "min_fold_in", r->remesh.min_fold_in);
  cJSON_AddNumberToObject(m, "min_fold", r->remesh.min_fold);
  cJSON_AddNumberToObject(m, "tips_removed", (double)r->remesh.tips_removed);
  cJSON_AddNumberToObject(m, "ears_cut", (double)r->remesh.ears_cut);
  cJSON_AddNumberToObject(m, "cleanups", (double)r->remesh.cleanups);
  cJSON_AddNumberToObject(m, "dist_max_mm", r->remesh.dist_max);
  cJSON_AddNumberToObject(m, "dist_mean_mm", r->remesh.dist_mean);
  cJSON_AddNumberToObject(o, "vertices", t->vertices);
  cJSON_AddNumberToObject(o, "tets", t->tets);
  cJSON_AddNumberToObject(o, "steiner", t->cdt.steiner);
  cJSON_AddNumberToObject(o, "volume_mm3", t->check.volume);
  cJSON_AddNumberToObject(o, "surface_volume_mm3", t->surface_volume);
  cJSON_AddNumberToObject(o, "min_dihedral", t->check.min_dihedral);
  cJSON_AddNumberToObject(o, "max_dihedral", t->check.max_dihedral);
  cJSON_AddNumberToObject(o, "max_radius_edge", t->check.max_radius_edge);
  cJSON_AddNumberToObject(o, "t_mc", r->t_surface);
  cJSON_AddNumberToObject(o, "t_remesh", r->t_remesh);
  cJSON_AddNumberToObject(o, "t_tetra", t->t_tetra);
  cJSON_AddNumberToObject(o, "t_check_write", t->t_check + t->t_write);
  add_degraded(o, t->degraded, t->reason);
  cJSON *b = cJSON_AddObjectToObject(o, "quality_bar");
  cJSON_AddNumberToObject(b, "min_dihedral", PIPE_BAR_MIN_DIHEDRAL);
  cJSON_AddNumberToObject(b, "max_dihedral", PIPE_BAR_MAX_DIHEDRAL);
  cJSON_AddNumberToObject(b, "floor_min_dihedral", PIPE_FLOOR_MIN_DIHEDRAL);
  cJSON_AddBoolToObject(b, "met", !t->below_bar);
  cJSON_AddBoolToObject(b, "below_floor", t->below_floor);
  return 0;
}

int pipe_tetra_json(cJSON *o, const struct pipe_tetra_report *r)
{
  const struct cdt_stats *st = &r->cdt;
  cJSON_AddNumberToObject(o, "flipped_components", r->flipped);
  cJSON_AddNumberToObject(o, "vertices", r->vertices);
  cJSON_AddNumberToObject(o, "tets", r->tets);
  cJSON_AddNumberToObject(o, "steiner", st->steiner);
  cJSON_AddNumberToObject(o, "steiner_surface", st->steiner_surface);
  cJSON_AddNumberToObject(o, "refined", st->refined);
  cJSON_AddNumberToObject(o, "slivers_flipped", st->slivers_flipped);
  cJSON_AddNumberToObject(o, "slivers_pulled", st->slivers_pulled);
  cJSON_AddNumberToObject(o, "slivers_inserted", st->slivers_inserted);
  cJSON_AddNumberToObject(o, "min_dihedral", st->min_dihedral);
  cJSON_AddNumberToObject(o, "max_dihedral", st->max_dihedral);
  cJSON_AddNumberToObject(o, "t_read_check", r->t_orient);
  cJSON_AddNumberToObject(o, "t_delaunay", st->t_delaunay);
  cJSON_AddNumberToObject(o, "t_recover", st->t_recover);
  cJSON_AddNumberToObject(o, "t_quality", st->t_quality);
  cJSON_AddNumberToObject(o, "t_mesh", r->t_tetra);
  cJSON_AddItemToObject(o, "hist_before", long_array(st->hist_before, CDT_HIST_BINS));
  cJSON_AddItemToObject(o, "hist_after", long_array(st->hist_after, CDT_HIST_BINS));
  cJSON_AddBoolToObject(o, "quality_fallback", st->quality_fallback);
  add_degraded(o, r->degraded, r->reason);
  return 0;
}

int pipe_quality_json(cJSON *o, const struct tetmesh_report *r)
{
  cJSON_AddNumberToObject(o, "min_dihedral", r->min_dihedral);
  cJSON_AddNumberToObject(o, "max_dihedral", r->max_dihedral);
  cJSON_AddNumberToObject(o, "max_radius_edge", r->max_radius_edge);
  cJSON_AddNumberToObject(o, "volume_mm3", r->volume);
  cJSON *d = cJSON_AddObjectToObject(o, "dihedral_hist");
  cJSON_AddNumberToObject(d, "bin_degrees", 180.0 / TETMESH_DIH_BINS);
  cJSON_AddItemToObject(d, "counts", long_array(r->dihedral_hist, TETMESH_DIH_BINS));
  cJSON *e = cJSON_AddObjectToObject(o, "radius_edge_hist");
  double up[TETMESH_RE_BINS - 1];
  for (int i = 0; i + 1 < TETMESH_RE_BINS; i++) up[i] = tetmesh_re_edges[i];
  cJSON_AddItemToObject(e, "upper_edges", cJSON_CreateDoubleArray(up, TETMESH_RE_BINS - 1));
  cJSON_AddItemToObject(e, "counts", long_array(r->radius_edge_hist, TETMESH_RE_BINS));
  return 0;
}
