/* api_schedule: the scheduler's view (see api_schedule.h). */
#include "api_schedule.h"

#include "api_jobs.h"
#include "jobq.h"
#include "tp_err.h"

#include <cjson/cJSON.h>
#include <pthread.h>
#include <stdlib.h>
#include <stdio.h>
#include <string.h>

static pthread_mutex_t mu = PTHREAD_MUTEX_INITIALIZER;
static struct api_schedule_view view;
static int have_view;

void api_schedule_publish(const struct api_schedule_view *v)
{
  pthread_mutex_lock(&mu);
  view = *v;
  have_view = 1;
  pthread_mutex_unlock(&mu);
}

struct qcount { long by_class[2]; };

static int count_job(void *arg, const struct jobq_job *j)
{
  struct qcount *q = arg;
  q->by_class[j->cls == JOBQ_ON_DEMAND ? 0 : 1]++;
  return 0;
}

static cJSON *numbers(const double *v, int n)
{
  cJSON *a = cJSON_CreateArray();
  for (int i = 0; a && i < n; i++) cJSON_AddItemToArray(a, cJSON_CreateNumber((double)(long long)(v[i] * 1000 + 0.5) / 1000));
  return a;
}

int api_schedule_get(const struct http_req *req, struct http_resp *resp)
{
  static const char *const types[] = {"weekday", "saturday", "sunday"};
  struct api_schedule_view *v = malloc(sizeof *v);
  if (!v) return http_error(resp, 500, "out of memory");
  pthread_mutex_lock(&mu);
  int have = have_view;
  if (have) *v = view;
  pthread_mutex_unlock(&mu);
  if (!have) {
    free(v);
    return http_error(resp, 503, "the scheduler has not published its first view yet");
  }
  struct qcount q = {{0, 0}}, r = {{0, 0}};
  if (jobq_list(req->ctx->jobq, JOBQ_QUEUED, NULL, 1000000, count_job, &q) != 0 ||
      jobq_list(req->ctx->jobq, JOBQ_RUNNING, NULL, 1000000, count_job, &r) != 0) {
    free(v);
    return http_error(resp, 503, "job queue unavailable");
  }
  cJSON *o = cJSON_CreateObject();
  if (!o) { free(v); return http_error(resp, 500, "out of memory"); }
  char t[40];
  cJSON_AddStringToObject(o, "policy", v->policy);
  cJSON *c = cJSON_AddObjectToObject(o, "clock");
  api_jobs_time(v->clock_now, t, sizeof t);
  cJSON_AddStringToObject(c, "now", t);
  cJSON_AddNumberToObject(c, "speed", v->clock_speed);
  cJSON_AddBoolToObject(c, "virtual", v->virtual_clock);
  cJSON_AddStringToObject(c, "timezone", v->timezone);
  char ymd[16];
  snprintf(ymd, sizeof ymd, "%04d-%02d-%02d", v->ymd / 10000, v->ymd / 100 % 100, v->ymd % 100);
  cJSON_AddStringToObject(o, "date", ymd);
  cJSON_AddStringToObject(o, "day_type", types[v->day_type >= 0 && v->day_type < 3 ? v->day_type : 0]);
  cJSON_AddNumberToObject(o, "bin_minutes", 15);
  cJSON_AddNumberToObject(o, "bin_now", v->bin_now);
  cJSON_AddItemToObject(o, "mean", numbers(v->mean, PEAK_BINS));
  cJSON_AddItemToObject(o, "upper", numbers(v->upper, PEAK_BINS));
  cJSON *pk = cJSON_AddArrayToObject(o, "peak");
  for (int i = 0; pk && i < PEAK_BINS; i++) cJSON_AddItemToArray(pk, cJSON_CreateBool(v->peak[i]));
  cJSON_AddItemToObject(o, "today", numbers(v->today, PEAK_BINS));
  cJSON *res = cJSON_AddObjectToObject(o, "reservation");
  cJSON_AddNumberToObject(res, "slots", v->slots);
  cJSON_AddNumberToObject(res, "reserved", v->reserve);
  cJSON *rb = cJSON_AddArrayToObject(res, "by_bin");
  for (int i = 0; rb && i < PEAK_BINS; i++)
    cJSON_AddItemToArray(rb, v->reserve_bin[i] < 0 ? cJSON_CreateNull() : cJSON_CreateNumber(v->reserve_bin[i]));
  cJSON_AddNumberToObject(res, "od_share", (double)(long long)(v->od_share * 10000 + 0.5) / 10000);
  if (v->next_peak > 0) {
    api_jobs_time(v->next_peak, t, sizeof t);
    cJSON_AddStringToObject(res, "next_peak", t);
  } else cJSON_AddNullToObject(res, "next_peak");
  cJSON *svc = cJSON_AddObjectToObject(o, "service_s");
  for (int i = 0; svc && i < v->nprof; i++) cJSON_AddNumberToObject(svc, v->prof[i].name, (double)(long long)(v->prof[i].service_s * 10 + 0.5) / 10);
  cJSON *calls = cJSON_AddObjectToObject(o, "calls");
  cJSON_AddNumberToObject(calls, "read", (double)v->calls_seen);
  cJSON_AddNumberToObject(calls, "counted", (double)v->calls_counted);
  cJSON *qq = cJSON_AddObjectToObject(o, "queue");
  cJSON *qd = cJSON_AddObjectToObject(qq, "queued");
  cJSON_AddNumberToObject(qd, "on-demand", (double)q.by_class[0]);
  cJSON_AddNumberToObject(qd, "auto", (double)q.by_class[1]);
  cJSON *rn = cJSON_AddObjectToObject(qq, "running");
  cJSON_AddNumberToObject(rn, "on-demand", (double)r.by_class[0]);
  cJSON_AddNumberToObject(rn, "auto", (double)r.by_class[1]);
  free(v);
  resp->status = 200;
  resp->body = o;
  return 0;
}
