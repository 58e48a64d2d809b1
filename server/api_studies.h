/* api_studies: finding studies.
 *   GET /api/v1/studies?PatientID=&PatientName=&StudyDate=&Modality=&AccessionNumber=&limit=&offset=
 *       200 {"studies": [...], "total", "limit", "offset", "more"}, newest StudyDate first
 *   GET /api/v1/studies/{StudyInstanceUID}          200 the study
 *   GET /api/v1/studies/{StudyInstanceUID}/series   200 {"series": [...]} by SeriesNumber
 * Matching follows DICOM (PS3.4 C.2.2.2): an empty value or "*" matches everything, "*" any run
 * of characters and "?" one; PatientName case-insensitively (ASCII), the others exactly; StudyDate
 * one date YYYYMMDD or a range YYYYMMDD-YYYYMMDD, -YYYYMMDD, YYYYMMDD-; Modality matches a study
 * with a series of it. Errors: 400 invalid_query (a bad value, named) or unknown_parameter,
 * 400 invalid_uid, 404 unknown_study, 503 the index. See docs/api.md. */
#ifndef API_STUDIES_H
#define API_STUDIES_H

#include <stddef.h>

#include "http.h"

int api_studies_list(const struct http_req *req, struct http_resp *resp);
int api_studies_get(const struct http_req *req, struct http_resp *resp);
int api_studies_series(const struct http_req *req, struct http_resp *resp);

/* ---- shared with api_series and api_instances ---- */

struct cJSON;
struct idx_series;

/* 0 if every query parameter of the request is one of known (NULL-terminated), else -1 with resp
 * set to 400 unknown_parameter naming the first other one. */
int api_studies_known(const struct http_req *req, struct http_resp *resp, const char *const *known);
/* ?limit= (default def, 1..max) and ?offset= (default 0): 0, or -1 with resp set to 400
 * invalid_query naming the parameter. */
int api_studies_page(const struct http_req *req, struct http_resp *resp, long def, long max, long *limit,
                     long *offset);
/* A series as the API shows it (new object, freed by the caller with cJSON_Delete; NULL on OOM). */
struct cJSON *api_studies_series_json(const struct idx_series *s);

/* ---- pure helpers (unit-tested) ---- */

/* A DICOM match value as an SQL GLOB pattern into out (n bytes): "*" and "?" stay wildcards,
 * GLOB's own "[" is escaped as "[[]". 0, 1 if the value matches everything (empty or only "*":
 * no filter), TP_ERANGE if out is too small, TP_EINVAL for a control character. */
int api_studies_glob(const char *v, char *out, size_t n);
/* The same as a LIKE pattern with ESCAPE '\': "*" -> "%", "?" -> "_", and "%", "_", "\" escaped. */
int api_studies_like(const char *v, char *out, size_t n);
/* A StudyDate value: YYYYMMDD, YYYYMMDD-YYYYMMDD, -YYYYMMDD or YYYYMMDD- (real calendar dates,
 * the start not after the end). 0 with from and to (9 bytes each; "" for an open end), 1 for an
 * empty value (no filter), TP_EINVAL otherwise. */
int api_studies_dates(const char *v, char from[9], char to[9]);
/* A decimal integer in [lo, hi] (digits only): 0 and *out, or TP_EINVAL. */
int api_studies_int(const char *v, long lo, long hi, long *out);

#endif
