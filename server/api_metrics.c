/* api_metrics: the scrape (see api_metrics.h). Counters and histograms are kept as they happen
 * by metrics.c; what is a state rather than an event (jobs by state) is read here, at scrape
 * time, so that it is never out of step with the queue. */
#include "api_metrics.h"

#include "jobq.h"
#include "log.h"
#include "metrics.h"
#include "tp_err.h"

#include <stdlib.h>

int api_metrics_get(const struct http_req *req, struct http_resp *resp)
{
  if (req->ctx->jobq) {
    int64_t by_state[5];
    int rc = jobq_counts(req->ctx->jobq, by_state);
    if (rc == 0)
      for (int s = JOBQ_QUEUED; s <= JOBQ_CANCELLED; s++)
        metrics_set(METRICS_JOBS, by_state[s], jobq_state_name((enum jobq_state)s), NULL, NULL);
    else
      log_warn("http", "metrics: cannot count the jobs error=%s", tp_strerror(rc));
  }
  char *text = NULL;
  size_t len = 0;
  if (metrics_render(&text, &len)) return http_error(resp, 500, "out of memory");
  return http_text(resp, 200, "text/plain; version=0.0.4; charset=utf-8", text, len);
}
