/* api_results: result states and file downloads (see api_results.h). The files are served by
 * http_resp_file, which opens only paths below DATA/results and never follows a symbolic link;
 * the path, size and hash come from the result row, never from the request. */
#include "api_results.h"

#include "api_jobs.h"
#include "jobq.h"
#include "jobspec.h"
#include "metrics.h"
#include "tp_err.h"
#include "uid.h"

#include <cjson/cJSON.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define JOBS_SCANNED 500   /* newest jobs of a series looked at for the states */
#define RETRY_AFTER_S 5

/* The path's {uid} and the series row: 0, or resp set (400, 404, 503). */
static int series_of(const struct http_req *req, struct http_resp *resp, const char **uid, struct idx_series *s)
{
  *uid = http_param(req, "uid");
  if (uid_check(*uid) != 0)
    return http_errorf(resp, 400, "invalid_uid", "malformed Series Instance UID: %s", uid_reason(*uid)), -1;
  int rc = idx_series_get(req->ctx->idx, *uid, s);
  if (rc == TP_ENOENT) return http_errorf(resp, 404, "unknown_series", "no such series"), -1;
  if (rc) return api_jobs_store_error(resp, rc, "series"), -1;
  return 0;
}

static int profile_index(const char *name)
{
  const char *const *p = jobspec_profiles();
  for (int i = 0; p[i] && i < API_RESULTS_MAX_PROFILES; i++)
    if (strcmp(p[i], name) == 0) return i;
  return -1;
}

static int scan_job(void *arg, const struct jobq_job *j)
{
  struct api_results_scan *sc = arg;
  int i = profile_index(j->profile);
  if (i < 0) return 0;
  if (!sc->has_latest[i]) { sc->latest[i] = *j; sc->has_latest[i] = 1; }
  if (!sc->has_active[i] && (j->state == JOBQ_QUEUED || j->state == JOBQ_RUNNING)) {
    sc->active[i] = *j;
    sc->has_active[i] = 1;
  }
  return 0;
}

static int scan_result(void *arg, const struct jobq_result *r)
{
  struct api_results_scan *sc = arg;
  int i = profile_index(r->profile);
  if (i >= 0) { sc->result[i] = *r; sc->has_result[i] = 1; }
  return 0;
}

int api_results_scan(struct jobq *q, const char *uid, struct api_results_scan *sc)
{
  memset(sc, 0, sizeof *sc);
  int rc = jobq_list(q, -1, uid, JOBS_SCANNED, scan_job, sc);
  if (!rc) rc = jobq_results_of(q, uid, scan_result, sc);
  return rc;
}

const struct jobq_job *api_results_scan_job(const struct api_results_scan *sc, int i)
{
  return sc->has_active[i] ? &sc->active[i] : sc->has_latest[i] ? &sc->latest[i] : NULL;
}

static const char *file_route(const char *kind)
{
  return strcmp(kind, "mask") == 0 ? "mask" : strcmp(kind, "mesh") == 0 ? "mesh"
         : strcmp(kind, "volume") == 0 ? "volume" : NULL;
}

static cJSON *result_json(const struct jobq_result *r)
{
  cJSON *o = cJSON_CreateObject();
  if (!o) return NULL;
  char buf[256];
  cJSON_AddNumberToObject(o, "job_id", (double)r->job_id);
  api_jobs_time(r->created_at, buf, sizeof buf);
  cJSON_AddStringToObject(o, "created_at", buf);
  cJSON_AddBoolToObject(o, "stale", r->stale != 0);
  cJSON_AddBoolToObject(o, "degraded", r->degraded != 0);
  cJSON *files = cJSON_AddArrayToObject(o, "files");
  for (int k = 0; files && k < r->nfiles && k < 4; k++) {
    const struct jobq_file *f = &r->files[k];
    cJSON *fo = cJSON_CreateObject();
    if (!fo) break;
    cJSON_AddStringToObject(fo, "kind", f->kind);
    cJSON_AddNumberToObject(fo, "size", (double)f->size);
    cJSON_AddStringToObject(fo, "hash", f->hash);
    const char *route = file_route(f->kind);
    if (route) {
      snprintf(buf, sizeof buf, "/api/v1/series/%s/%s?profile=%s", r->series_uid, route, r->profile);
      cJSON_AddStringToObject(fo, "url", buf);
    } else {
      cJSON_AddNullToObject(fo, "url");
    }
    cJSON_AddItemToArray(files, fo);
  }
  return o;
}

int api_results_get(const struct http_req *req, struct http_resp *resp)
{
  const char *uid;
  struct idx_series s;
  if (series_of(req, resp, &uid, &s)) return 0;
  struct api_results_scan *sc = malloc(sizeof *sc);
  if (!sc) return http_error(resp, 500, "out of memory");
  int rc = api_results_scan(req->ctx->jobq, uid, sc);
  if (rc) {
    free(sc);
    return http_errorf(resp, 503, "unavailable", "job queue lookup failed: %s", tp_strerror(rc));
  }
  cJSON *o = cJSON_CreateObject();
  cJSON *arr = NULL;
  if (o) {
    cJSON_AddStringToObject(o, "series_uid", uid);
    cJSON_AddStringToObject(o, "series_state", s.stable ? "stable" : "receiving");
    arr = cJSON_AddArrayToObject(o, "profiles");
  }
  const char *const *profiles = jobspec_profiles();
  for (int i = 0; arr && profiles[i] && i < API_RESULTS_MAX_PROFILES; i++) {
    if (!sc->has_latest[i] && !sc->has_result[i]) continue;
    cJSON *p = cJSON_CreateObject();
    if (!p) break;
    cJSON_AddStringToObject(p, "profile", profiles[i]);
    const struct jobq_job *job = api_results_scan_job(sc, i);
    const char *state = "none";
    if (sc->has_result[i]) state = sc->result[i].stale ? "stale" : "done";
    else if (job && job->state == JOBQ_QUEUED) state = "queued";
    else if (job && job->state == JOBQ_RUNNING) state = "running";
    else if (job && job->state == JOBQ_FAILED) state = "failed";
    cJSON_AddStringToObject(p, "state", state);
    if (job && job->state == JOBQ_RUNNING) {
      cJSON *pr = cJSON_AddObjectToObject(p, "progress");
      if (pr) {
        if (job->stage[0]) cJSON_AddStringToObject(pr, "stage", job->stage);
        else cJSON_AddNullToObject(pr, "stage");
        cJSON_AddNumberToObject(pr, "fraction", job->fraction < 0 ? 0 : job->fraction > 1 ? 1 : job->fraction);
      }
    }
    if (job && job->state == JOBQ_FAILED && !sc->has_result[i]) cJSON_AddStringToObject(p, "reason", job->reason);
    if (job) cJSON_AddItemToObject(p, "job", api_jobs_json(job));
    if (sc->has_result[i]) cJSON_AddItemToObject(p, "result", result_json(&sc->result[i]));
    cJSON_AddItemToArray(arr, p);
  }
  free(sc);
  return http_json(resp, 200, o);
}

/* The newest job of (series, profile, params {}). */
struct find_default { const char *profile; struct jobq_job job; int found; };

static int find_default_job(void *arg, const struct jobq_job *j)
{
  struct find_default *f = arg;
  if (strcmp(j->profile, f->profile) != 0 || strcmp(j->params, "{}") != 0) return 0;
  f->job = *j;
  f->found = 1;
  return 1;  /* newest first: the first is the last one */
}

/* the results-served counter is the mask and mesh hit rate: the volume a viewer fetches beside a
 * mask it already has is not counted */
static void served(const char *kind, const char *outcome)
{
  if (strcmp(kind, "volume") != 0) metrics_result_served(kind, outcome);
}

static int serve(const struct http_req *req, struct http_resp *resp, const char *kind)
{
  const char *uid = http_param(req, "uid");
  if (uid_check(uid) != 0)
    return http_errorf(resp, 400, "invalid_uid", "malformed Series Instance UID: %s", uid_reason(uid));
  const char *profile = http_query(req, "profile");
  if (!profile || !*profile)
    return http_errorf(resp, 400, "missing_profile", "profile: the query parameter is required (?profile=ct-bone)");
  if (!jobspec_profile_known(profile))
    return http_errorf(resp, 400, "unknown_profile", "profile: unknown profile \"%.64s\"", profile);
  struct idx_series s;
  if (series_of(req, resp, &uid, &s)) return 0;

  struct jobq_result r;
  int rc = jobq_result_get(req->ctx->jobq, uid, profile, &r);
  if (rc && rc != TP_ENOENT) return http_errorf(resp, 503, "unavailable", "result lookup failed: %s", tp_strerror(rc));
  for (int k = 0; rc == 0 && k < r.nfiles && k < 4; k++) {
    const struct jobq_file *f = &r.files[k];
    if (strcmp(f->kind, kind) != 0) continue;
    char name[160];
    int nii = strcmp(kind, "mesh") != 0; /* mask and volume are .nii.gz */
    snprintf(name, sizeof name, "%s_%s_%s.%s", uid, profile, kind, nii ? "nii.gz" : "vtu");
    struct http_file hf = {f->path, f->size, f->hash, r.created_at,
                           nii ? "application/gzip" : "application/vnd.vtk.vtu", name};
    if (r.stale) http_header_add(resp, "X-Tetrapacs-Stale", "1");
    if (r.degraded) http_header_add(resp, "X-Tetrapacs-Degraded", "1");
    served(kind, "ready");
    return http_resp_file(req, resp, &hf);
  }

  /* not computed (or not this kind): where its job stands. A series still receiving gets its job
   * too: it is queued now and starts once the series is stable (jobq_claim), so a client that asks
   * right after the push learns where to look instead of being told to come back. */
  (void)s;
  struct find_default fd;
  memset(&fd, 0, sizeof fd);
  fd.profile = profile;
  rc = jobq_list(req->ctx->jobq, -1, uid, JOBS_SCANNED, find_default_job, &fd);
  if (rc < 0) return http_errorf(resp, 503, "unavailable", "job lookup failed: %s", tp_strerror(rc));
  if (fd.found && fd.job.state == JOBQ_FAILED) {
    http_errorf(resp, 422, "job_failed", "the last job of this result failed: %s (POST .../jobs to retry)",
                fd.job.reason[0] ? fd.job.reason : "no reason recorded");
    if (resp->body) cJSON_AddItemToObject(resp->body, "job", api_jobs_json(&fd.job));
    http_header_add(resp, "Location", "/api/v1/jobs/%" PRId64, fd.job.id);
    served(kind, "failed");
    return 0;
  }
  /* a profile that cannot run without params (ct-organ's seed) is not asked for by a GET */
  char err[512] = "";
  if (jobspec_check_params(profile, NULL, err, sizeof err) != 0)
    return http_errorf(resp, 400, "params_required", "%s needs params (%s): POST /api/v1/series/%s/jobs", profile,
                       err, uid);
  struct jobq_job j;
  int created = 0;
  if ((rc = api_jobs_enqueue(req->ctx, uid, profile, "{}", &j, &created)))
    return http_errorf(resp, 503, "unavailable", "cannot queue the job: %s", tp_strerror(rc));
  served(kind, "queued");
  return api_jobs_accepted(resp, &j, !created, RETRY_AFTER_S);
}

int api_results_mask(const struct http_req *req, struct http_resp *resp) { return serve(req, resp, "mask"); }
int api_results_mesh(const struct http_req *req, struct http_resp *resp) { return serve(req, resp, "mesh"); }
int api_results_volume(const struct http_req *req, struct http_resp *resp) { return serve(req, resp, "volume"); }
