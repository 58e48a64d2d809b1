/* api_schedule: the scheduler's view (see api_schedule.h). */
#include "api_schedule.h"

#include "api_jobs.h"
#include "jobq.h"
#include "tp_err.h"

#include <cjson/cJSON.h>
#include <pthread.h>
#include <stdint.h>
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

static double deadline_of(const struct api_schedule_view *v, const struct jobq_job *j)
{
  if (v->sched.policy != SCHED_POL_PEAK || j->cls != JOBQ_AUTO) return 0;
  if (j->state != JOBQ_QUEUED && j->state != JOBQ_RUNNING) return 0;
  return sched_deadline(&v->sched, j);
}

int api_schedule_deadline(const struct jobq_job *j, double *out)
{
  pthread_mutex_lock(&mu);
  double d = have_view ? deadline_of(&view, j) : 0;
  pthread_mutex_unlock(&mu);
  if (!(d > 0)) return TP_ENOENT;
  *out = d;
  return 0;
}

/* One job of the queue as the view lists it (the queue's rows are copied out of the list). */
struct qjob {
  int64_t id;
  char series_uid[65], profile[32];
  enum jobq_class cls;
  enum jobq_state state;
  enum jobq_urgency urgency;
  double created_at, wanted_at, deadline;   /* 0 = none */
};

struct qscan {
  long count[2][2];                 /* [queued, running][on-demand, auto] */
  const struct api_schedule_view *v;
  struct qjob *jobs;
  size_t n, cap;
};

static int count_job(void *arg, const struct jobq_job *j)
{
  struct qscan *q = arg;
  q->count[j->state == JOBQ_RUNNING][j->cls == JOBQ_ON_DEMAND ? 0 : 1]++;
  if (q->n == q->cap) {
    size_t nc = q->cap ? q->cap * 2 : 64;
    struct qjob *p = realloc(q->jobs, nc * sizeof *p);
    if (!p) return TP_ENOMEM;
    q->jobs = p;
    q->cap = nc;
  }
  struct qjob *e = &q->jobs[q->n++];
  e->id = j->id;
  snprintf(e->series_uid, sizeof e->series_uid, "%s", j->series_uid);
  snprintf(e->profile, sizeof e->profile, "%s", j->profile);
  e->cls = j->cls;
  e->state = j->state;
  e->urgency = j->urgency;
  e->created_at = j->created_at;
  e->wanted_at = j->wanted_at;
  e->deadline = deadline_of(q->v, j);
  return 0;
}

/* Running first, then on-demand, then by deadline (none last), then the oldest: near the order
 * of the claims (sched_pick's least slack compares whole steps of the deadlines). */
static int cmp_qjob(const void *pa, const void *pb)
{
  const struct qjob *a = pa, *b = pb;
  if ((a->state == JOBQ_RUNNING) != (b->state == JOBQ_RUNNING)) return a->state == JOBQ_RUNNING ? -1 : 1;
  if (a->cls != b->cls) return a->cls == JOBQ_ON_DEMAND ? -1 : 1;
  if ((a->deadline > 0) != (b->deadline > 0)) return a->deadline > 0 ? -1 : 1;
  if (a->deadline != b->deadline) return a->deadline < b->deadline ? -1 : 1;
  return a->id < b->id ? -1 : a->id > b->id;
}

static void add_time(cJSON *o, const char *key, double t)
{
  char buf[40];
  if (!(t > 0)) { cJSON_AddNullToObject(o, key); return; }
  api_jobs_time(t, buf, sizeof buf);
  cJSON_AddStringToObject(o, key, buf);
}

static cJSON *queue_jobs(struct qjob *v, size_t n)
{
  qsort(v, n, sizeof *v, cmp_qjob);
  cJSON *a = cJSON_CreateArray();
  for (size_t i = 0; a && i < n && i < API_SCHEDULE_JOBS; i++) {
    cJSON *o = cJSON_CreateObject();
    if (!o) break;
    cJSON_AddItemToArray(a, o);
    cJSON_AddNumberToObject(o, "id", (double)v[i].id);
    cJSON_AddStringToObject(o, "series_uid", v[i].series_uid);
    cJSON_AddStringToObject(o, "profile", v[i].profile);
    cJSON_AddStringToObject(o, "class", jobq_class_name(v[i].cls));
    cJSON_AddStringToObject(o, "state", jobq_state_name(v[i].state));
    const char *u = jobq_urgency_name(v[i].urgency);
    if (*u) cJSON_AddStringToObject(o, "urgency", u);
    else cJSON_AddNullToObject(o, "urgency");
    add_time(o, "created_at", v[i].created_at);
    add_time(o, "wanted_at", v[i].wanted_at);
    add_time(o, "deadline", v[i].deadline);
  }
  return a;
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
  struct qscan q = {{{0, 0}, {0, 0}}, v, NULL, 0, 0};
  int rc = jobq_list(req->ctx->jobq, JOBQ_QUEUED, NULL, 1000000, count_job, &q);
  if (!rc) rc = jobq_list(req->ctx->jobq, JOBQ_RUNNING, NULL, 1000000, count_job, &q);
  if (rc) {
    free(q.jobs);
    free(v);
    return rc == TP_ENOMEM ? http_error(resp, 500, "out of memory") : http_error(resp, 503, "job queue unavailable");
  }
  cJSON *o = cJSON_CreateObject();
  if (!o) { free(q.jobs); free(v); return http_error(resp, 500, "out of memory"); }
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
  cJSON_AddNumberToObject(qd, "on-demand", (double)q.count[0][0]);
  cJSON_AddNumberToObject(qd, "auto", (double)q.count[0][1]);
  cJSON *rn = cJSON_AddObjectToObject(qq, "running");
  cJSON_AddNumberToObject(rn, "on-demand", (double)q.count[1][0]);
  cJSON_AddNumberToObject(rn, "auto", (double)q.count[1][1]);
  cJSON *qj = queue_jobs(q.jobs, q.n);
  if (!qq || !cJSON_AddItemToObject(qq, "jobs", qj)) cJSON_Delete(qj);
  free(q.jobs);
  free(v);
  resp->status = 200;
  resp->body = o;
  return 0;
}
