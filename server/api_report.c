/* api_report: a result's report.json (see api_report.h), served as a file of the result (its
 * path, size and hash from the result row) by http_resp_file, like the mask and the mesh. */
#include "api_report.h"

#include "api_jobs.h"
#include "api_studies.h"
#include "idx.h"
#include "jobq.h"
#include "jobspec.h"
#include "tp_err.h"
#include "uid.h"

#include <stdio.h>
#include <string.h>

int api_report_get(const struct http_req *req, struct http_resp *resp)
{
  static const char *const known[] = {"profile", NULL};
  const char *uid = http_param(req, "uid");
  if (uid_check(uid) != 0)
    return http_errorf(resp, 400, "invalid_uid", "malformed Series Instance UID: %s", uid_reason(uid));
  if (api_studies_known(req, resp, known)) return 0;
  const char *profile = http_query(req, "profile");
  if (!profile || !*profile)
    return http_errorf(resp, 400, "missing_profile", "profile: the query parameter is required (?profile=ct-bone)");
  if (!jobspec_profile_known(profile))
    return http_errorf(resp, 400, "unknown_profile", "profile: unknown profile \"%.64s\"", profile);
  if (!req->ctx->jobq) return http_errorf(resp, 503, "unavailable", "the job queue is not running");
  struct idx_series s;
  int rc = idx_series_get(req->ctx->idx, uid, &s);
  if (rc == TP_ENOENT) return http_errorf(resp, 404, "unknown_series", "no such series");
  if (rc) return api_jobs_store_error(resp, rc, "series");
  struct jobq_result r;
  rc = jobq_result_get(req->ctx->jobq, uid, profile, &r);
  if (rc == TP_ENOENT) return http_errorf(resp, 404, "no_result", "no result of %s for this series", profile);
  if (rc) return http_errorf(resp, 503, "unavailable", "result lookup failed: %s", tp_strerror(rc));
  for (int k = 0; k < r.nfiles && k < 4; k++) {
    const struct jobq_file *f = &r.files[k];
    if (strcmp(f->kind, "report") != 0) continue;
    char name[160];
    snprintf(name, sizeof name, "%s_%s_report.json", uid, profile);
    struct http_file hf = {f->path, f->size, f->hash, r.created_at, "application/json", name};
    if (r.stale) http_header_add(resp, "X-Tetrapacs-Stale", "1");
    return http_resp_file(req, resp, &hf);
  }
  return http_errorf(resp, 404, "no_result", "the result of %s has no report", profile);
}
