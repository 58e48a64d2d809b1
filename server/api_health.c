/* api_health: the health resource, used by monitoring and by the tests to know that the
 * server is up (see api_health.h). */
#include "api_health.h"

#include "jobq.h"
#include "tp_err.h"
#include "version.h"

#include <cjson/cJSON.h>
#include <sys/time.h>

int api_health_get(const struct http_req *req, struct http_resp *resp)
{
  struct idx_counts c;
  int64_t free_mb = -1;
  if (idx_counts(req->ctx->idx, &c) != 0) return http_error(resp, 503, "index unavailable");
  if (store_free_mb(req->ctx->store, &free_mb) != 0) free_mb = -1;
  cJSON *o = cJSON_CreateObject();
  if (!o) return http_error(resp, 500, "out of memory");
  /* an index that takes no writes makes the service unhealthy: 503, and why */
  char why[512];
  int ix_failed = idx_status(req->ctx->idx, why, sizeof why);
  cJSON_AddStringToObject(o, "status", ix_failed ? "error" : "ok");
  if (ix_failed) cJSON_AddStringToObject(o, "error", why);
  cJSON_AddStringToObject(o, "version", TP_VERSION);
  cJSON_AddStringToObject(o, "aet", req->ctx->cfg->aet);
  cJSON_AddNumberToObject(o, "studies", (double)c.studies);
  cJSON_AddNumberToObject(o, "series", (double)c.series);
  cJSON_AddNumberToObject(o, "instances", (double)c.instances);
  cJSON_AddNumberToObject(o, "free_disk_mb", (double)free_mb);
  if (req->ctx->started_at > 0) {
    struct timeval tv;
    gettimeofday(&tv, NULL);
    double up = (double)tv.tv_sec + tv.tv_usec / 1e6 - req->ctx->started_at;
    cJSON_AddNumberToObject(o, "uptime_s", up < 0 ? 0 : (double)(long long)up);
  }
  /* the job queue: how much work waits and runs (monitoring sees a growing queue or failures) */
  int64_t by[5];
  if (req->ctx->jobq && jobq_counts(req->ctx->jobq, by) == 0) {
    cJSON *j = cJSON_AddObjectToObject(o, "jobs");
    for (int i = 0; j && i < 5; i++) cJSON_AddNumberToObject(j, jobq_state_name((enum jobq_state)i), (double)by[i]);
  }
  resp->status = ix_failed ? 503 : 200;
  resp->body = o;
  return 0;
}
