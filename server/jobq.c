/* jobq: dispatch to the backend and the names of states and classes (see jobq.h). */
#include "jobq.h"

#include "tp_err.h"

#include <string.h>
#include <strings.h>

int jobq_enqueue(struct jobq *q, const char *series_uid, const char *profile, const char *params,
                 enum jobq_class cls, double now, struct jobq_job *out, int *created)
{
  return q->ops->enqueue(q, series_uid, profile, params, cls, now, out, created);
}

int jobq_get(struct jobq *q, int64_t id, struct jobq_job *out) { return q->ops->get(q, id, out); }

int jobq_list(struct jobq *q, int state, const char *series_uid, long limit, jobq_job_cb cb, void *arg)
{
  return q->ops->list(q, state, series_uid, limit, cb, arg);
}

int jobq_claim(struct jobq *q, double now, int (*pick)(void *, const struct jobq_job *, size_t), void *pick_arg,
               struct jobq_job *out)
{
  return q->ops->claim(q, now, pick, pick_arg, out);
}

int jobq_set_pid(struct jobq *q, int64_t id, long pid) { return q->ops->set_pid(q, id, pid); }

int jobq_progress(struct jobq *q, int64_t id, const char *stage, double fraction)
{
  return q->ops->progress(q, id, stage, fraction);
}

int jobq_finish(struct jobq *q, int64_t id, enum jobq_state state, int exit_status, const char *reason, double now,
                const struct jobq_result *result)
{
  return q->ops->finish(q, id, state, exit_status, reason, now, result);
}

int jobq_retry(struct jobq *q, int64_t id, int exit_status, const char *reason, double next_try_at, int uncount)
{
  return q->ops->retry(q, id, exit_status, reason, next_try_at, uncount);
}

int jobq_cancel(struct jobq *q, int64_t id, double now, struct jobq_job *out)
{
  return q->ops->cancel(q, id, now, out);
}

int jobq_running(struct jobq *q, jobq_job_cb cb, void *arg) { return q->ops->running(q, cb, arg); }

int jobq_recover(struct jobq *q, double now, jobq_job_cb cb, void *arg) { return q->ops->recover(q, now, cb, arg); }

int jobq_result_get(struct jobq *q, const char *series_uid, const char *profile, struct jobq_result *out)
{
  return q->ops->result_get(q, series_uid, profile, out);
}

int jobq_results_of(struct jobq *q, const char *series_uid, int (*cb)(void *, const struct jobq_result *), void *arg)
{
  return q->ops->results_of(q, series_uid, cb, arg);
}

int jobq_mark_stale(struct jobq *q, const char *series_uid, double last_instance_at)
{
  return q->ops->mark_stale(q, series_uid, last_instance_at);
}

int jobq_log_access(struct jobq *q, const struct jobq_access *v, size_t n) { return q->ops->log_access(q, v, n); }
int jobq_prune_access(struct jobq *q, double before, long batch, long *deleted)
{
  return q->ops->prune_access(q, before, batch, deleted);
}

int jobq_calls_since(struct jobq *q, int64_t after_id, double since, long limit,
                     int (*cb)(void *arg, const struct jobq_call *c), void *arg)
{
  return q->ops->calls_since ? q->ops->calls_since(q, after_id, since, limit, cb, arg) : TP_ENOTSUP;
}

int jobq_counts(struct jobq *q, int64_t by_state[5])
{
  return q->ops->counts ? q->ops->counts(q, by_state) : TP_ENOTSUP;
}

void jobq_close(struct jobq *q)
{
  if (q) q->ops->close(q);
}

static const char *const state_names[] = {"queued", "running", "done", "failed", "cancelled"};

const char *jobq_state_name(enum jobq_state s)
{
  return (unsigned)s < sizeof state_names / sizeof state_names[0] ? state_names[s] : "unknown";
}

int jobq_state_parse(const char *s)
{
  for (size_t i = 0; s && i < sizeof state_names / sizeof state_names[0]; i++)
    if (!strcmp(s, state_names[i])) return (int)i;
  return -1;
}

const char *jobq_class_name(enum jobq_class c) { return c == JOBQ_AUTO ? "auto" : "on-demand"; }

static const char *const urgency_names[] = {"", "LOW", "MEDIUM", "ROUTINE", "HIGH", "STAT"};

const char *jobq_urgency_name(enum jobq_urgency u)
{
  return (unsigned)u < sizeof urgency_names / sizeof urgency_names[0] ? urgency_names[u] : "";
}

enum jobq_urgency jobq_urgency_parse(const char *s)
{
  if (!s) return JOBQ_URG_NONE;
  while (*s == ' ') s++;
  size_t n = strlen(s);
  while (n && s[n - 1] == ' ') n--;
  for (size_t i = 1; i < sizeof urgency_names / sizeof urgency_names[0]; i++)
    if (n == strlen(urgency_names[i]) && !strncasecmp(s, urgency_names[i], n)) return (enum jobq_urgency)i;
  return JOBQ_URG_NONE;
}
