/* api_jobs: the job resource (see api_jobs.h). Every write goes through jobq (durable when it
 * returns); the pool is woken through ctx->kick after an enqueue, never waited for. */
#include "api_jobs.h"

#include "api_schedule.h"
#include "jobspec.h"
#include "tp_err.h"
#include "uid.h"

#include <cjson/cJSON.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/time.h>
#include <time.h>

#define LIST_DEFAULT 100
#define LIST_MAX 1000

static double now_s(void)
{
  struct timeval tv;
  gettimeofday(&tv, NULL);
  return (double)tv.tv_sec + tv.tv_usec / 1e6;
}

void api_jobs_time(double t, char *buf, size_t n)
{
  time_t s = (time_t)t;
  int ms = (int)((t - (double)s) * 1000.0);
  if (ms < 0) ms = 0;
  if (ms > 999) ms = 999;
  struct tm tm;
  gmtime_r(&s, &tm);
  snprintf(buf, n, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday,
           tm.tm_hour, tm.tm_min, tm.tm_sec, ms);
}

static void add_time(cJSON *o, const char *key, double t)
{
  if (t <= 0) { cJSON_AddNullToObject(o, key); return; }
  char buf[40];
  api_jobs_time(t, buf, sizeof buf);
  cJSON_AddStringToObject(o, key, buf);
}

cJSON *api_jobs_json(const struct jobq_job *j)
{
  cJSON *o = cJSON_CreateObject();
  if (!o) return NULL;
  char buf[256];
  cJSON_AddNumberToObject(o, "id", (double)j->id);
  cJSON_AddStringToObject(o, "series_uid", j->series_uid);
  cJSON_AddStringToObject(o, "profile", j->profile);
  cJSON *params = cJSON_Parse(j->params);
  if (params) cJSON_AddItemToObject(o, "params", params);
  else cJSON_AddStringToObject(o, "params", j->params);
  cJSON_AddStringToObject(o, "state", jobq_state_name(j->state));
  cJSON_AddStringToObject(o, "class", jobq_class_name(j->cls));
  cJSON_AddNumberToObject(o, "attempts", j->attempts);
  cJSON *pr = cJSON_AddObjectToObject(o, "progress");
  if (pr) {
    if (j->stage[0]) cJSON_AddStringToObject(pr, "stage", j->stage);
    else cJSON_AddNullToObject(pr, "stage");
    double f = j->state == JOBQ_DONE ? 1.0 : j->fraction;
    cJSON_AddNumberToObject(pr, "fraction", f < 0 ? 0 : f > 1 ? 1 : f);
  }
  add_time(o, "created_at", j->created_at);
  add_time(o, "started_at", j->started_at);
  add_time(o, "finished_at", j->finished_at);
  add_time(o, "next_try_at", j->state == JOBQ_QUEUED ? j->next_try_at : 0);
  if (j->exit_status >= 0) cJSON_AddNumberToObject(o, "exit_status", j->exit_status);
  else cJSON_AddNullToObject(o, "exit_status");
  if (j->reason[0]) cJSON_AddStringToObject(o, "reason", j->reason);
  else cJSON_AddNullToObject(o, "reason");
  cJSON_AddBoolToObject(o, "degraded", j->degraded != 0);
  cJSON_AddBoolToObject(o, "cancel_requested", j->cancel_requested != 0);
  /* the study's tags as the job took them from its series, and the deadline they give it */
  const char *u = jobq_urgency_name(j->urgency);
  if (*u) cJSON_AddStringToObject(o, "urgency", u);
  else cJSON_AddNullToObject(o, "urgency");
  add_time(o, "wanted_at", j->wanted_at);
  double deadline = 0;
  add_time(o, "deadline", api_schedule_deadline(j, &deadline) == 0 ? deadline : 0);
  cJSON *ln = cJSON_AddObjectToObject(o, "links");
  if (ln) {
    snprintf(buf, sizeof buf, "/api/v1/jobs/%" PRId64, j->id);
    cJSON_AddStringToObject(ln, "self", buf);
    snprintf(buf, sizeof buf, "/api/v1/series/%s/results", j->series_uid);
    cJSON_AddStringToObject(ln, "results", buf);
    snprintf(buf, sizeof buf, "/api/v1/series/%s/mask?profile=%s", j->series_uid, j->profile);
    cJSON_AddStringToObject(ln, "mask", buf);
    snprintf(buf, sizeof buf, "/api/v1/series/%s/mesh?profile=%s", j->series_uid, j->profile);
    cJSON_AddStringToObject(ln, "mesh", buf);
  }
  return o;
}

int api_jobs_store_error(struct http_resp *resp, int rc, const char *what)
{
  if (rc == TP_ENOENT) return http_errorf(resp, 404, "not_found", "no such %s", what);
  return http_errorf(resp, 503, "unavailable", "%s lookup failed: %s", what, tp_strerror(rc));
}

int api_jobs_enqueue(const struct http_ctx *ctx, const char *series_uid, const char *profile, const char *params,
                     struct jobq_job *out, int *created)
{
  int rc = jobq_enqueue(ctx->jobq, series_uid, profile, params, JOBQ_ON_DEMAND, now_s(), out, created);
  if (rc == 0 && ctx->kick) ctx->kick(ctx->kick_arg);
  return rc;
}

int api_jobs_accepted(struct http_resp *resp, const struct jobq_job *j, int joined, int retry_after_s)
{
  cJSON *o = api_jobs_json(j);
  if (o && joined >= 0) cJSON_AddBoolToObject(o, "joined", joined != 0);
  http_json(resp, 202, o);
  if (resp->status == 202) {
    http_header_add(resp, "Location", "/api/v1/jobs/%" PRId64, j->id);
    if (retry_after_s > 0) http_header_add(resp, "Retry-After", "%d", retry_after_s);
  }
  return 0;
}

/* The path's {uid}: 0, or resp set to 400. */
static int series_param(const struct http_req *req, struct http_resp *resp, const char **uid)
{
  *uid = http_param(req, "uid");
  if (uid_check(*uid) != 0)
    return http_errorf(resp, 400, "invalid_uid", "malformed Series Instance UID: %s", uid_reason(*uid)), -1;
  return 0;
}

int api_jobs_post(const struct http_req *req, struct http_resp *resp)
{
  const char *uid;
  if (series_param(req, resp, &uid)) return 0;
  snprintf(resp->log_series, sizeof resp->log_series, "%s", uid);
  const cJSON *body;
  if (http_body_json(req, resp, &body)) return 0;
  if (!cJSON_IsObject(body)) return http_errorf(resp, 400, "invalid_body", "the body must be a JSON object");
  for (const cJSON *it = body->child; it; it = it->next)
    if (strcmp(it->string, "profile") != 0 && strcmp(it->string, "params") != 0)
      return http_errorf(resp, 400, "invalid_body", "%s: unknown field", it->string);
  const cJSON *jp = cJSON_GetObjectItemCaseSensitive(body, "profile");
  if (!cJSON_IsString(jp)) return http_errorf(resp, 400, "invalid_body", "profile: a string is required");
  const char *profile = jp->valuestring;
  if (!jobspec_profile_known(profile))
    return http_errorf(resp, 400, "unknown_profile", "profile: unknown profile \"%.64s\"", profile);
  snprintf(resp->log_profile, sizeof resp->log_profile, "%s", profile);
  const cJSON *params = cJSON_GetObjectItemCaseSensitive(body, "params");
  if (params && cJSON_IsNull(params)) params = NULL;
  if (params && !cJSON_IsObject(params)) return http_errorf(resp, 400, "invalid_params", "params: an object is required");
  char err[512] = "";
  int rc = jobspec_check_params(profile, params, err, sizeof err);
  if (rc == TP_EPROFILE) return http_errorf(resp, 400, "unknown_profile", "profile: unknown profile \"%s\"", profile);
  if (rc) return http_errorf(resp, 400, "invalid_params", "%s", err[0] ? err : tp_strerror(rc));
  struct idx_series s;
  rc = idx_series_get(req->ctx->idx, uid, &s);
  if (rc == TP_ENOENT) return http_errorf(resp, 404, "unknown_series", "no such series");
  if (rc) return api_jobs_store_error(resp, rc, "series");
  if (!s.stable)
    return http_errorf(resp, 409, "series_receiving", "the series is still receiving instances; retry when it is stable");
  char *canon = jobspec_params_canon(params);
  if (!canon) return http_error(resp, 500, "out of memory");
  if (strlen(canon) >= JOBQ_PARAMS_MAX) {
    free(canon);
    return http_errorf(resp, 400, "invalid_params", "params: longer than %d characters", JOBQ_PARAMS_MAX - 1);
  }
  struct jobq_job j;
  int created = 0;
  rc = api_jobs_enqueue(req->ctx, uid, profile, canon, &j, &created);
  free(canon);
  if (rc) return http_errorf(resp, 503, "unavailable", "cannot queue the job: %s", tp_strerror(rc));
  return api_jobs_accepted(resp, &j, !created, 0);
}

/* A job id path parameter: 0 and *id, or resp set to 400. */
static int id_param(const struct http_req *req, struct http_resp *resp, int64_t *id)
{
  const char *s = http_param(req, "id");
  int64_t v = 0;
  size_t n = s ? strlen(s) : 0;
  int ok = n >= 1 && n <= 18;
  for (size_t i = 0; ok && i < n; i++) {
    if (s[i] < '0' || s[i] > '9') ok = 0;
    else v = v * 10 + (s[i] - '0');
  }
  if (!ok || v < 1) return http_errorf(resp, 400, "invalid_id", "malformed job id (a positive integer)"), -1;
  *id = v;
  return 0;
}

static int job_answer(struct http_resp *resp, const struct jobq_job *j)
{
  snprintf(resp->log_series, sizeof resp->log_series, "%s", j->series_uid);
  snprintf(resp->log_profile, sizeof resp->log_profile, "%s", j->profile);
  return http_json(resp, 200, api_jobs_json(j));
}

int api_jobs_get(const struct http_req *req, struct http_resp *resp)
{
  int64_t id;
  if (id_param(req, resp, &id)) return 0;
  struct jobq_job j;
  int rc = jobq_get(req->ctx->jobq, id, &j);
  if (rc) return api_jobs_store_error(resp, rc, "job");
  return job_answer(resp, &j);
}

int api_jobs_delete(const struct http_req *req, struct http_resp *resp)
{
  int64_t id;
  if (id_param(req, resp, &id)) return 0;
  struct jobq_job j;
  int rc = jobq_cancel(req->ctx->jobq, id, now_s(), &j);
  if (rc) return api_jobs_store_error(resp, rc, "job");
  /* a running job's cancel is carried out by the pool: wake it */
  if (req->ctx->kick) req->ctx->kick(req->ctx->kick_arg);
  return job_answer(resp, &j);
}

static int list_add(void *arg, const struct jobq_job *j)
{
  cJSON *o = api_jobs_json(j);
  if (!o) return TP_ENOMEM;
  cJSON_AddItemToArray(arg, o);
  return 0;
}

int api_jobs_list(const struct http_req *req, struct http_resp *resp)
{
  int state = -1;
  const char *s = http_query(req, "state");
  if (s && *s && (state = jobq_state_parse(s)) < 0)
    return http_errorf(resp, 400, "invalid_query",
                       "state: unknown state \"%.32s\" (queued, running, done, failed, cancelled)", s);
  const char *series = http_query(req, "series");
  if (series && !*series) series = NULL;
  if (series && uid_check(series) != 0)
    return http_errorf(resp, 400, "invalid_uid", "series: malformed Series Instance UID: %s", uid_reason(series));
  if (series) snprintf(resp->log_series, sizeof resp->log_series, "%s", series);
  long limit = LIST_DEFAULT;
  const char *l = http_query(req, "limit");
  if (l && *l) {
    char *end;
    limit = strtol(l, &end, 10);
    if (*end || limit < 1 || limit > LIST_MAX || l[0] < '0' || l[0] > '9')
      return http_errorf(resp, 400, "invalid_query", "limit: an integer from 1 to %d", LIST_MAX);
  }
  cJSON *o = cJSON_CreateObject();
  cJSON *arr = o ? cJSON_AddArrayToObject(o, "jobs") : NULL;
  if (!arr) { cJSON_Delete(o); return http_error(resp, 500, "out of memory"); }
  int rc = jobq_list(req->ctx->jobq, state, series, limit, list_add, arr);
  if (rc) {
    cJSON_Delete(o);
    return http_errorf(resp, 503, "unavailable", "job list failed: %s", tp_strerror(rc));
  }
  return http_json(resp, 200, o);
}
