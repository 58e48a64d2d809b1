/* api_instances: instance lists and stored DICOM files (see api_instances.h). */
#include "api_instances.h"

#include "api_jobs.h"
#include "api_series.h"
#include "api_studies.h"
#include "idx.h"
#include "tp_err.h"
#include "uid.h"

#include <cjson/cJSON.h>
#include <stdio.h>
#include <string.h>

#define LIST_DEFAULT 1000
#define LIST_MAX 10000

static cJSON *instance_json(const struct idx_inst *in)
{
  cJSON *o = cJSON_CreateObject();
  if (!o) return NULL;
  char url[128];
  double p[3];
  cJSON_AddStringToObject(o, "SOPInstanceUID", in->sop_uid);
  if (in->has_instance_number) cJSON_AddNumberToObject(o, "InstanceNumber", (double)in->instance_number);
  else cJSON_AddNullToObject(o, "InstanceNumber");
  if (api_series_numbers(in->image_position, p, 3))
    cJSON_AddItemToObject(o, "ImagePositionPatient", cJSON_CreateDoubleArray(p, 3));
  else
    cJSON_AddNullToObject(o, "ImagePositionPatient");
  cJSON_AddNumberToObject(o, "size", (double)in->size);
  cJSON_AddStringToObject(o, "hash", in->hash);
  snprintf(url, sizeof url, "/api/v1/instances/%s/file", in->sop_uid);
  cJSON_AddStringToObject(o, "url", url);
  return o;
}

static int add_instance(void *arg, const struct idx_inst *in)
{
  cJSON *o = instance_json(in);
  if (!o) return TP_ENOMEM;
  cJSON_AddItemToArray(arg, o);
  return 0;
}

int api_instances_list(const struct http_req *req, struct http_resp *resp)
{
  static const char *const known[] = {"limit", "offset", NULL};
  const char *uid = http_param(req, "uid");
  if (uid_check(uid) != 0)
    return http_errorf(resp, 400, "invalid_uid", "malformed Series Instance UID: %s", uid_reason(uid));
  long limit, offset;
  if (api_studies_known(req, resp, known) || api_studies_page(req, resp, LIST_DEFAULT, LIST_MAX, &limit, &offset))
    return 0;
  cJSON *o = cJSON_CreateObject();
  cJSON *arr = o ? cJSON_AddArrayToObject(o, "instances") : NULL;
  if (!arr) {
    cJSON_Delete(o);
    return http_error(resp, 500, "out of memory");
  }
  int64_t total = 0;
  int rc = idx_series_instances(req->ctx->idx, uid, limit, offset, add_instance, arr, &total);
  if (rc) {
    cJSON_Delete(o);
    if (rc == TP_ENOENT) return http_errorf(resp, 404, "unknown_series", "no such series");
    if (rc == TP_ENOMEM) return http_error(resp, 500, "out of memory");
    return api_jobs_store_error(resp, rc, "instance");
  }
  cJSON_AddStringToObject(o, "SeriesInstanceUID", uid);
  cJSON_AddNumberToObject(o, "total", (double)total);
  cJSON_AddNumberToObject(o, "limit", (double)limit);
  cJSON_AddNumberToObject(o, "offset", (double)offset);
  cJSON_AddBoolToObject(o, "more", offset + cJSON_GetArraySize(arr) < total);
  return http_json(resp, 200, o);
}

/* n numbers of "a\b..." as an array, or null. */
static void add_numbers(cJSON *o, const char *key, const char *v, int n)
{
  double x[6];
  if (n <= 6 && api_series_numbers(v, x, n)) cJSON_AddItemToObject(o, key, cJSON_CreateDoubleArray(x, n));
  else cJSON_AddNullToObject(o, key);
}

/* The path's {uid} (no query parameters known) and its instance row: 0, or resp set (400, 404,
 * 503) and -1. */
static int instance_of(const struct http_req *req, struct http_resp *resp, struct idx_inst *in)
{
  static const char *const known[] = {NULL};
  const char *uid = http_param(req, "uid");
  if (uid_check(uid) != 0)
    return http_errorf(resp, 400, "invalid_uid", "malformed SOP Instance UID: %s", uid_reason(uid)), -1;
  if (api_studies_known(req, resp, known)) return -1;
  int rc = idx_instance_get(req->ctx->idx, uid, in);
  if (rc == TP_ENOENT) return http_errorf(resp, 404, "unknown_instance", "no such instance"), -1;
  if (rc) return api_jobs_store_error(resp, rc, "instance"), -1;
  return 0;
}

int api_instances_get(const struct http_req *req, struct http_resp *resp)
{
  struct idx_inst in;
  if (instance_of(req, resp, &in)) return 0;
  cJSON *o = instance_json(&in);
  if (!o) return http_error(resp, 500, "out of memory");
  char buf[64];
  cJSON_AddStringToObject(o, "SeriesInstanceUID", in.series_uid);
  if (in.rows > 0) cJSON_AddNumberToObject(o, "Rows", (double)in.rows);
  else cJSON_AddNullToObject(o, "Rows");
  if (in.columns > 0) cJSON_AddNumberToObject(o, "Columns", (double)in.columns);
  else cJSON_AddNullToObject(o, "Columns");
  add_numbers(o, "PixelSpacing", in.pixel_spacing, 2);
  add_numbers(o, "ImageOrientationPatient", in.image_orientation, 6);
  api_jobs_time(in.received_at, buf, sizeof buf);
  cJSON_AddStringToObject(o, "received_at", buf);
  snprintf(resp->log_series, sizeof resp->log_series, "%s", in.series_uid);
  return http_json(resp, 200, o);
}

int api_instances_file(const struct http_req *req, struct http_resp *resp)
{
  struct idx_inst in;
  if (instance_of(req, resp, &in)) return 0;
  char name[80];
  snprintf(name, sizeof name, "%s.dcm", in.sop_uid);
  snprintf(resp->log_series, sizeof resp->log_series, "%s", in.series_uid);
  struct http_file f = {in.path, in.size, in.hash, in.received_at, "application/dicom", name};
  return http_resp_dicom_file(req, resp, &f);
}
