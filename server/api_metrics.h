/* api_metrics: GET /api/v1/metrics, the process's metrics (metrics.h) in the Prometheus text
 * exposition format 0.0.4. Open, or a read token, by metrics_auth (the route's role). */
#ifndef API_METRICS_H
#define API_METRICS_H

#include "http.h"

/* 200 text/plain; version=0.0.4 with every family; the job gauges are read from the queue now
 * (left at their last values if it cannot be read: the scrape still answers). */
int api_metrics_get(const struct http_req *req, struct http_resp *resp);

#endif
