/* api_health: GET /api/v1/health. */
#ifndef API_HEALTH_H
#define API_HEALTH_H

#include "http.h"

/* 200 {"status":"ok","version":...,"aet":...,"studies":N,"series":N,"instances":N,"free_disk_mb":N};
 * 503 {"error":...} if the index cannot be read. */
int api_health_get(const struct http_req *req, struct http_resp *resp);

#endif
