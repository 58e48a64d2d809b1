/* api_series: one series with its geometry and its results' states (see api_series.h). The
 * geometry is computed from the index rows at each request (a series' rows are read once, a
 * few hundred of them), so that it is always that of the instances stored now; the result
 * states come from the job queue's read-only lookups (jobq_list, jobq_results_of). */
#include "api_series.h"

#include "api_jobs.h"
#include "api_results.h"
#include "api_studies.h"
#include "idx.h"
#include "jobq.h"
#include "jobspec.h"
#include "tp_err.h"
#include "uid.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- pure helpers ---- */

int api_series_numbers(const char *s, double *out, int n)
{
  if (!s || !*s) return 0;
  const char *p = s;
  for (int i = 0; i < n; i++) {
    char *end;
    double v = strtod(p, &end);
    if (end == p || !isfinite(v)) return 0;
    out[i] = v;
    while (*end == ' ') end++;
    if (i < n - 1) {
      if (*end != '\\') return 0;
      p = end + 1;
    } else if (*end) {
      return 0;
    }
  }
  return 1;
}

static int cmp_double(const void *a, const void *b)
{
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

static int close_to(const double *a, const double *b, int n, double tol)
{
  for (int i = 0; i < n; i++)
    if (fabs(a[i] - b[i]) > tol) return 0;
  return 1;
}

void api_series_geometry(const struct api_series_slice *v, size_t n, struct api_series_geom *g)
{
  memset(g, 0, sizeof *g);
  double *d = NULL;
  if (n == 0) {
    snprintf(g->reason, sizeof g->reason, "the series has no instance");
    return;
  }
  const struct api_series_slice *a = &v[0];
  for (size_t i = 0; i < n; i++) {
    if (!v[i].has_ps || !v[i].has_iop) {
      snprintf(g->reason, sizeof g->reason,
               "PixelSpacing or ImageOrientationPatient not in the index (instances stored before index schema "
               "version 5, or the attribute is absent)");
      return;
    }
    if (!v[i].has_ipp) {
      snprintf(g->reason, sizeof g->reason, "ImagePositionPatient absent from an instance");
      return;
    }
    if (v[i].rows <= 0 || v[i].columns <= 0 || v[i].rows != a->rows || v[i].columns != a->columns) {
      snprintf(g->reason, sizeof g->reason, "Rows and Columns absent or not the same in every instance");
      return;
    }
    if (!close_to(v[i].ps, a->ps, 2, 1e-4) || !close_to(v[i].iop, a->iop, 6, 1e-4)) {
      snprintf(g->reason, sizeof g->reason, "PixelSpacing or ImageOrientationPatient not the same in every instance");
      return;
    }
  }
  const double *r = a->iop, *c = a->iop + 3;
  double nv[3] = {r[1] * c[2] - r[2] * c[1], r[2] * c[0] - r[0] * c[2], r[0] * c[1] - r[1] * c[0]};
  double len = sqrt(nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2]);
  if (!(len > 1e-6) || !(a->ps[0] > 0) || !(a->ps[1] > 0)) {
    snprintf(g->reason, sizeof g->reason, "degenerate ImageOrientationPatient or PixelSpacing");
    return;
  }
  for (int k = 0; k < 3; k++) g->normal[k] = nv[k] / len;
  if (!(d = malloc(n * sizeof *d))) {
    snprintf(g->reason, sizeof g->reason, "out of memory");
    return;
  }
  for (size_t i = 0; i < n; i++)
    d[i] = v[i].ipp[0] * g->normal[0] + v[i].ipp[1] * g->normal[1] + v[i].ipp[2] * g->normal[2];
  qsort(d, n, sizeof *d, cmp_double);
  g->known = 1;
  g->dims[0] = a->columns;
  g->dims[1] = a->rows;
  g->dims[2] = (long)n;
  g->pixel_spacing[0] = a->ps[0];
  g->pixel_spacing[1] = a->ps[1];
  memcpy(g->orientation, a->iop, sizeof g->orientation);
  g->spacing_mm[0] = a->ps[1];
  g->spacing_mm[1] = a->ps[0];
  if (n > 1) {
    g->has_slice_spacing = 1;
    g->slice_spacing = (d[n - 1] - d[0]) / (double)(n - 1);
    g->spacing_mm[2] = g->slice_spacing;
    double tol = fmax(0.01 * g->slice_spacing, 0.01);
    g->uniform = 1;
    for (size_t i = 1; i < n; i++)
      if (fabs((d[i] - d[i - 1]) - g->slice_spacing) > tol) g->uniform = 0;
  }
  free(d);
}

/* ---- the geometry from the index ---- */

struct slices { struct api_series_slice *v; size_t n, cap; };

static int add_slice(void *arg, const struct idx_inst *in)
{
  struct slices *s = arg;
  if (s->n == s->cap) {
    size_t nc = s->cap ? s->cap * 2 : 256;
    struct api_series_slice *p = realloc(s->v, nc * sizeof *p);
    if (!p) return TP_ENOMEM;
    s->v = p;
    s->cap = nc;
  }
  struct api_series_slice *e = &s->v[s->n++];
  memset(e, 0, sizeof *e);
  e->rows = in->rows;
  e->columns = in->columns;
  e->has_ps = api_series_numbers(in->pixel_spacing, e->ps, 2);
  e->has_iop = api_series_numbers(in->image_orientation, e->iop, 6);
  e->has_ipp = api_series_numbers(in->image_position, e->ipp, 3);
  return 0;
}

static cJSON *geometry_json(const struct api_series_geom *g)
{
  cJSON *o = cJSON_CreateObject();
  if (!o) return NULL;
  double dims[3] = {(double)g->dims[0], (double)g->dims[1], (double)g->dims[2]};
  cJSON_AddItemToObject(o, "dims", cJSON_CreateDoubleArray(dims, 3));
  cJSON_AddNumberToObject(o, "rows", (double)g->dims[1]);
  cJSON_AddNumberToObject(o, "columns", (double)g->dims[0]);
  cJSON_AddNumberToObject(o, "slices", (double)g->dims[2]);
  cJSON_AddItemToObject(o, "pixel_spacing", cJSON_CreateDoubleArray(g->pixel_spacing, 2));
  if (g->has_slice_spacing) {
    cJSON_AddNumberToObject(o, "slice_spacing", g->slice_spacing);
    cJSON_AddItemToObject(o, "spacing_mm", cJSON_CreateDoubleArray(g->spacing_mm, 3));
  } else {
    cJSON_AddNullToObject(o, "slice_spacing");
    cJSON_AddNullToObject(o, "spacing_mm");
  }
  cJSON_AddBoolToObject(o, "uniform", g->uniform != 0);
  cJSON_AddItemToObject(o, "orientation", cJSON_CreateDoubleArray(g->orientation, 6));
  cJSON_AddItemToObject(o, "normal", cJSON_CreateDoubleArray(g->normal, 3));
  cJSON_AddStringToObject(o, "frame", "LPS");
  return o;
}

/* ---- the results' states ---- */

/* {"profile": {"state", "job_id", "reason"?, "degraded"?, "report"?}} for every profile; NULL on a lookup
 * error (*rc set) or out of memory. */
static cJSON *results_json(const struct http_req *req, const char *uid, int *rc)
{
  *rc = 0;
  struct api_results_scan *sc = calloc(1, sizeof *sc);
  if (!sc) return NULL;
  if (req->ctx->jobq) *rc = api_results_scan(req->ctx->jobq, uid, sc);
  cJSON *o = *rc ? NULL : cJSON_CreateObject();
  const char *const *profiles = jobspec_profiles();
  char buf[256];
  for (int i = 0; o && profiles[i] && i < API_RESULTS_MAX_PROFILES; i++) {
    cJSON *p = cJSON_AddObjectToObject(o, profiles[i]);
    if (!p) break;
    const struct jobq_job *job = api_results_scan_job(sc, i);
    const char *state = "none";
    if (sc->has_result[i]) state = sc->result[i].stale ? "stale" : "ready";
    else if (job && job->state == JOBQ_QUEUED) state = "queued";
    else if (job && job->state == JOBQ_RUNNING) state = "running";
    else if (job && job->state == JOBQ_FAILED) state = "failed";
    cJSON_AddStringToObject(p, "state", state);
    if (job) cJSON_AddNumberToObject(p, "job_id", (double)job->id);
    else cJSON_AddNullToObject(p, "job_id");
    if (!sc->has_result[i] && job && job->state == JOBQ_FAILED)
      cJSON_AddStringToObject(p, "reason", job->reason[0] ? job->reason : "no reason recorded");
    if (sc->has_result[i]) {
      /* a mesh outside the quality bar is served, never silently: its report says why */
      cJSON_AddBoolToObject(p, "degraded", sc->result[i].degraded != 0);
      snprintf(buf, sizeof buf, "/api/v1/series/%s/report?profile=%s", uid, profiles[i]);
      cJSON_AddStringToObject(p, "report", buf);
    }
  }
  free(sc);
  return o;
}

/* ---- the handler ---- */

int api_series_get(const struct http_req *req, struct http_resp *resp)
{
  static const char *const known[] = {NULL};
  const char *uid = http_param(req, "uid");
  if (uid_check(uid) != 0)
    return http_errorf(resp, 400, "invalid_uid", "malformed Series Instance UID: %s", uid_reason(uid));
  struct idx_series s;
  int rc = idx_series_get(req->ctx->idx, uid, &s);
  if (rc == TP_ENOENT) return http_errorf(resp, 404, "unknown_series", "no such series");
  if (rc) return api_jobs_store_error(resp, rc, "series");
  if (api_studies_known(req, resp, known)) return 0;

  struct slices sl = {NULL, 0, 0};
  rc = idx_series_instances(req->ctx->idx, uid, -1, 0, add_slice, &sl, NULL);
  if (rc) {
    free(sl.v);
    if (rc == TP_ENOMEM) return http_error(resp, 500, "out of memory");
    return api_jobs_store_error(resp, rc, "series");
  }
  struct api_series_geom g;
  api_series_geometry(sl.v, sl.n, &g);
  free(sl.v);

  cJSON *results = results_json(req, uid, &rc);
  if (rc) return http_errorf(resp, 503, "unavailable", "job queue lookup failed: %s", tp_strerror(rc));
  cJSON *o = api_studies_series_json(&s);
  if (!o || !results) {
    cJSON_Delete(o);
    cJSON_Delete(results);
    return http_error(resp, 500, "out of memory");
  }
  if (g.known) {
    cJSON_AddItemToObject(o, "geometry", geometry_json(&g));
    cJSON_AddNullToObject(o, "geometry_unknown");
  } else {
    cJSON_AddNullToObject(o, "geometry");
    cJSON_AddStringToObject(o, "geometry_unknown", g.reason);
  }
  /* the study's tags as the index holds them (each job takes them when it is queued) */
  char url[128];
  const char *u = jobq_urgency_name(jobq_urgency_parse(s.urgency));
  if (*u) cJSON_AddStringToObject(o, "urgency", u);
  else cJSON_AddNullToObject(o, "urgency");
  if (s.wanted_at > 0) {
    api_jobs_time(s.wanted_at, url, sizeof url);
    cJSON_AddStringToObject(o, "wanted_at", url);
  } else cJSON_AddNullToObject(o, "wanted_at");
  cJSON_AddItemToObject(o, "results", results);
  snprintf(url, sizeof url, "/api/v1/series/%s/instances", uid);
  cJSON_AddStringToObject(o, "instances_url", url);
  return http_json(resp, 200, o);
}
