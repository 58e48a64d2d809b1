/* api_jobs: the job resource.
 *   POST   /api/v1/series/{uid}/jobs  {"profile": P, "params": {...}}  202 + Location (joined or new)
 *   GET    /api/v1/jobs?state=&series=&limit=                         200 {"jobs": [...]}
 *   GET    /api/v1/jobs/{id}                                          200 job
 *   DELETE /api/v1/jobs/{id}                                          200 job (cancelled or cancel requested)
 * Errors: 400 (malformed UID or id, unknown profile, bad params naming the field, invalid JSON,
 * bad query value), 404 (unknown series or job), 409 (series still receiving), 503 (queue or
 * index unavailable). See docs/api-results.md. */
#ifndef API_JOBS_H
#define API_JOBS_H

#include "http.h"
#include "jobq.h"

int api_jobs_post(const struct http_req *req, struct http_resp *resp);
int api_jobs_list(const struct http_req *req, struct http_resp *resp);
int api_jobs_get(const struct http_req *req, struct http_resp *resp);
int api_jobs_delete(const struct http_req *req, struct http_resp *resp);

/* ---- shared with api_results ---- */

/* The job as the API shows it (new object, freed by the caller with cJSON_Delete; NULL on OOM),
 * with its urgency and requested time and, while the scheduler orders it, its deadline
 * (api_schedule_deadline). */
struct cJSON *api_jobs_json(const struct jobq_job *j);
/* Enqueues (series, profile, canonical params) as on-demand, or joins the active job, and wakes
 * the pool (ctx->kick). jobq_enqueue's result. */
int api_jobs_enqueue(const struct http_ctx *ctx, const char *series_uid, const char *profile, const char *params,
                     struct jobq_job *out, int *created);
/* Sets resp to 202 with the job (and "joined" when given >= 0), Location and Retry-After (s > 0). */
int api_jobs_accepted(struct http_resp *resp, const struct jobq_job *j, int joined, int retry_after_s);
/* Unix seconds as "2026-12-21T19:04:18.123Z" into buf (n >= 32). */
void api_jobs_time(double t, char *buf, size_t n);
/* The answer for a jobq or idx error: 404 for TP_ENOENT (what names it), 503 otherwise. */
int api_jobs_store_error(struct http_resp *resp, int rc, const char *what);

#endif
