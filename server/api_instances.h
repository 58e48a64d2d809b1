/* api_instances: the instances of a series and their stored files.
 *   GET /api/v1/series/{SeriesInstanceUID}/instances?limit=&offset=
 *       200 {"instances": [...], "total", "limit", "offset", "more"} by InstanceNumber
 *   GET /api/v1/instances/{SOPInstanceUID}
 *       200 the instance: its series, number, position, pixel spacing, orientation, size, hash
 *   GET /api/v1/instances/{SOPInstanceUID}/file
 *       200/206/304/416 the DICOM file as stored (application/dicom), ETag = its stored hash,
 *       Last-Modified = when it was received
 * The file is the index row's path (below DATA/dicom, opened without following symbolic links,
 * its size checked against the row), never a path from the request. Errors: 400 invalid_uid,
 * invalid_query, unknown_parameter; 404 unknown_series, unknown_instance; 503 file_replaced
 * (being replaced; Retry-After: 1) or the index. See docs/api.md. */
#ifndef API_INSTANCES_H
#define API_INSTANCES_H

#include "http.h"

int api_instances_list(const struct http_req *req, struct http_resp *resp);
int api_instances_get(const struct http_req *req, struct http_resp *resp);
int api_instances_file(const struct http_req *req, struct http_resp *resp);

#endif
