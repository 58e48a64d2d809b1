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
#include "jobq.h"

#define API_RESULTS_MAX_PROFILES 16   /* profiles looked at, in jobspec_profiles() order */

/* What the scan of a series' jobs and results found, per index into jobspec_profiles(). */
struct api_results_scan {
  struct jobq_job latest[API_RESULTS_MAX_PROFILES];   /* newest job of any params */
  struct jobq_job active[API_RESULTS_MAX_PROFILES];   /* newest queued or running job */
  int has_latest[API_RESULTS_MAX_PROFILES], has_active[API_RESULTS_MAX_PROFILES];
  struct jobq_result result[API_RESULTS_MAX_PROFILES];
  int has_result[API_RESULTS_MAX_PROFILES];
};

/* Fills *sc (cleared first; the caller owns it, it is large: allocate it) from the newest jobs of
 * series uid and its results in q (borrowed). 0, or the negative code of the failed lookup. */
int api_results_scan(struct jobq *q, const char *uid, struct api_results_scan *sc);
/* The job that stands for profile i: the newest active one, else the newest; NULL if none.
 * Borrowed from sc. */
const struct jobq_job *api_results_scan_job(const struct api_results_scan *sc, int i);


int api_results_get(const struct http_req *req, struct http_resp *resp);
int api_results_mask(const struct http_req *req, struct http_resp *resp);
int api_results_mesh(const struct http_req *req, struct http_resp *resp);
/* GET /api/v1/series/{uid}/volume?profile=P: the job's volume.nii.gz (the series as loaded, int16
 * or float32, the mask's grid), served and queued as the mask is. */
int api_results_volume(const struct http_req *req, struct http_resp *resp);

#endif
