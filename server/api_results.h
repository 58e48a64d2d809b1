/* api_results: the results of a series.
 *   GET /api/v1/series/{uid}/results          200: per profile its state and files
 *   GET /api/v1/series/{uid}/mask?profile=P   200/206/304 the NIfTI (application/gzip)
 *   GET /api/v1/series/{uid}/mesh?profile=P   200/206/304 the VTU (application/vnd.vtk.vtu)
 *   GET /api/v1/series/{uid}/volume?profile=P 200/206/304 the volume NIfTI (application/gzip)
 * A mask or mesh not computed yet: 202 with the job (created on-demand with params {} if none
 * is active) and Location, Retry-After: 5; 409 while the series is receiving; 422 if the last
 * job of (series, profile, {}) failed (a GET never recreates a failed job: POST .../jobs does).
 * A stale result is served, with X-Tetrapacs-Stale: 1. See docs/api-results.md. */
#ifndef API_RESULTS_H
#define API_RESULTS_H

#include "http.h"

int api_results_get(const struct http_req *req, struct http_resp *resp);
int api_results_mask(const struct http_req *req, struct http_resp *resp);
int api_results_mesh(const struct http_req *req, struct http_resp *resp);
/* GET /api/v1/series/{uid}/volume?profile=P: the job's volume.nii.gz (the series as loaded, int16
 * or float32, the mask's grid), served and queued as the mask is. */
int api_results_volume(const struct http_req *req, struct http_resp *resp);

#endif
