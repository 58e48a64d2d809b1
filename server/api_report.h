/* api_report: the report of a series' result.
 *   GET /api/v1/series/{SeriesInstanceUID}/report?profile=P
 *       200/304 the report.json the worker wrote with the result (application/json: the job,
 *       params used, input, geometry, per-stage timings, the segmentation's figures (AOM where
 *       a reference exists), the mesh's quality histograms), ETag = its hash
 * Errors: 400 invalid_uid, missing_profile, unknown_profile; 404 unknown_series, no_result (the
 * profile has no result, or it has no report); 503 the job queue, result_replaced. */
#ifndef API_REPORT_H
#define API_REPORT_H

#include "http.h"

int api_report_get(const struct http_req *req, struct http_resp *resp);

#endif
