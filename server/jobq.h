/* jobq: the durable job queue and the results it produces, behind a backend interface (struct
 * jobq_ops, like struct idx_ops) so that a PostgreSQL backend, or workers on other hosts claiming
 * jobs through the API, is a backend and not a rewrite. The SQLite backend is jobq_sqlite.c
 * (tables jobs, results and access_log of schema.sql, version 4; jobs.urgency and wanted_at, 6).
 *
 * A job is one (series, profile, params) to compute; its life: queued -> running -> done |
 * failed | cancelled, with running -> queued again for a retry (attempts counted, next_try_at
 * in the future) and at start-up recovery. Enqueue is idempotent: while a job for the same
 * (series, profile, params) is queued or running, a second request joins it (an on-demand
 * request raises an auto job to on-demand). A result is one row per (series, profile): the
 * files the last successful job wrote, their sizes and hashes, and the stale flag (a late
 * instance arrived after it was computed).
 *
 * Every write is durable when it returns 0 (committed with synchronous=FULL). Every function is
 * safe to call from any thread. Strings in the structs are copies (fixed buffers). */
#ifndef JOBQ_H
#define JOBQ_H

#include <stddef.h>
#include <stdint.h>

enum jobq_state { JOBQ_QUEUED = 0, JOBQ_RUNNING, JOBQ_DONE, JOBQ_FAILED, JOBQ_CANCELLED };
enum jobq_class { JOBQ_ON_DEMAND = 0, JOBQ_AUTO = 1 };   /* on-demand is served first */
/* The study's urgency as the requesting system wrote it (Requested Procedure Priority
 * (0040,1003), or Priority (0000,0700)): NONE when absent or unknown (the job is ordered as
 * one without it). Higher is more urgent; docs/scheduler.md says what the policy does with each. */
enum jobq_urgency { JOBQ_URG_NONE = 0, JOBQ_URG_LOW, JOBQ_URG_MEDIUM, JOBQ_URG_ROUTINE, JOBQ_URG_HIGH, JOBQ_URG_STAT };

#define JOBQ_PARAMS_MAX 2048   /* canonical params text (jobspec_params_canon) */

struct jobq_job {
  int64_t id;
  char series_uid[65];
  char profile[32];
  char params[JOBQ_PARAMS_MAX];  /* canonical JSON text */
  enum jobq_state state;
  enum jobq_class cls;
  int attempts;                  /* starts so far (a recovered or retried run counts) */
  double created_at, started_at, finished_at, next_try_at;  /* Unix s; 0 = not yet */
  long pid;                      /* worker process while running, else 0 */
  int exit_status;               /* last worker exit status (-1: none; 128+N: signal N) */
  char reason[512];              /* why it failed or was retried ("" if none) */
  char stage[32];                /* progress: the stage running */
  double fraction;               /* progress of the whole job, 0..1 */
  int cancel_requested;          /* DELETE while running: the pool kills it */
  int degraded;                  /* done, but a stage fell back (see the report) */
  enum jobq_urgency urgency;     /* the series' urgency when the job was queued (schema 6) */
  double wanted_at;              /* the series' requested time, 0 = none: Unix s of the hospital's
                                  * wall clock as the DICOM wrote it, so on the scheduler's clock
                                  * (real time, except in a compressed replay: its virtual day) */
};

/* One file of a result. */
struct jobq_file {
  char kind[16];     /* "mask" | "mesh" | "report" | "volume" */
  char path[512];    /* relative to the data directory: results/<series>/<profile>/<name> */
  int64_t size;
  char hash[33];     /* XXH3-128 hex */
};

struct jobq_result {
  char series_uid[65];
  char profile[32];
  int64_t job_id;           /* the job that produced it */
  char params[JOBQ_PARAMS_MAX];  /* that job's params (canonical JSON) */
  double created_at;        /* when it was committed */
  double input_last_at;     /* the series' last_instance_at it was computed from */
  int stale;                /* a later instance arrived: still served, flagged */
  int degraded;
  int nfiles;
  struct jobq_file files[4];
};

/* One request of the access log (every request; the scheduler learns the call peaks from the
 * mask and mesh rows). */
struct jobq_access {
  double at;                /* Unix s */
  char route[64];           /* "mesh", "mask", "results", "jobs", "health", ..., "unknown" */
  char series_uid[65];      /* "" if none */
  char profile[32];         /* "" if none */
  char requester[64];       /* peer address */
  char token_name[64];      /* the bearer token's name, "" if none */
  int status;
  int64_t bytes;
  double latency_ms;
};

/* One result fetch read back for the call-peak model (jobq_calls_since). */
struct jobq_call {
  int64_t id;               /* access-log row id */
  double at;                /* Unix s */
  char series_uid[65];
  char requester[64];
  int status;               /* 200/206/304: served; 202: not ready yet (a miss) */
};

struct jobq;
typedef int (*jobq_job_cb)(void *arg, const struct jobq_job *job);

struct jobq_ops {
  const char *name;
  int (*enqueue)(struct jobq *, const char *series_uid, const char *profile, const char *params,
                 enum jobq_class cls, double now, struct jobq_job *out, int *created);
  int (*get)(struct jobq *, int64_t id, struct jobq_job *out);
  int (*list)(struct jobq *, int state, const char *series_uid, long limit, jobq_job_cb cb, void *arg);
  int (*claim)(struct jobq *, double now, int (*pick)(void *, const struct jobq_job *, size_t),
               void *pick_arg, struct jobq_job *out);
  int (*set_pid)(struct jobq *, int64_t id, long pid);
  int (*progress)(struct jobq *, int64_t id, const char *stage, double fraction);
  int (*finish)(struct jobq *, int64_t id, enum jobq_state state, int exit_status, const char *reason,
                double now, const struct jobq_result *result);
  int (*retry)(struct jobq *, int64_t id, int exit_status, const char *reason, double next_try_at,
               int uncount);
  int (*cancel)(struct jobq *, int64_t id, double now, struct jobq_job *out);
  int (*running)(struct jobq *, jobq_job_cb cb, void *arg);
  int (*recover)(struct jobq *, double now, jobq_job_cb cb, void *arg);
  int (*result_get)(struct jobq *, const char *series_uid, const char *profile, struct jobq_result *out);
  int (*results_of)(struct jobq *, const char *series_uid,
                    int (*cb)(void *, const struct jobq_result *), void *arg);
  int (*mark_stale)(struct jobq *, const char *series_uid, double last_instance_at);
  int (*log_access)(struct jobq *, const struct jobq_access *v, size_t n);
  int (*prune_access)(struct jobq *, double before, long batch, long *deleted);
  int (*counts)(struct jobq *, int64_t by_state[5]);
  int (*calls_since)(struct jobq *, int64_t after_id, double since, long limit,
                     int (*cb)(void *, const struct jobq_call *), void *arg);
  void (*close)(struct jobq *);
};

/* Every backend's handle starts with this. */
struct jobq { const struct jobq_ops *ops; };

/* Queues a job, or joins the active (queued or running) one with the same series, profile and
 * params: *created says which; *out is the job either way. An on-demand request raises a queued
 * auto job to on-demand. params is canonical text (jobspec_params_canon). A new job takes the
 * urgency and requested time of its series as the index holds them then (the SQLite backend
 * copies them from the series row in the same statement: schema version 6). */
int jobq_enqueue(struct jobq *q, const char *series_uid, const char *profile, const char *params,
                 enum jobq_class cls, double now, struct jobq_job *out, int *created);
/* 0 and *out, or TP_ENOENT. */
int jobq_get(struct jobq *q, int64_t id, struct jobq_job *out);
/* Calls cb for jobs (newest first, at most limit) in one state (-1: any) of one series (NULL:
 * any); a non-zero return of cb stops the walk and is returned. */
int jobq_list(struct jobq *q, int state, const char *series_uid, long limit, jobq_job_cb cb, void *arg);
/* Takes the next job to run: the queued jobs whose next_try_at <= now are handed to pick (the
 * scheduler's one decision: it returns the index of the job to run, or -1 for none), and the
 * chosen one becomes running (attempts + 1, started_at = now). TP_ENOENT if none is taken. */
int jobq_claim(struct jobq *q, double now, int (*pick)(void *arg, const struct jobq_job *v, size_t n),
               void *pick_arg, struct jobq_job *out);
int jobq_set_pid(struct jobq *q, int64_t id, long pid);
/* Progress of a running job (not every call needs to be durable: a lost one is repainted by
 * the next). */
int jobq_progress(struct jobq *q, int64_t id, const char *stage, double fraction);
/* Ends a running job: done (with result, which replaces the (series, profile) result row and
 * clears its stale flag, in the same transaction), failed or cancelled (result NULL). */
int jobq_finish(struct jobq *q, int64_t id, enum jobq_state state, int exit_status, const char *reason,
                double now, const struct jobq_result *result);
/* A running job back to queued after a retryable failure, to be tried at next_try_at; uncount = 1
 * takes its attempt back (a graceful stop interrupted it: not the job's fault). */
int jobq_retry(struct jobq *q, int64_t id, int exit_status, const char *reason, double next_try_at, int uncount);
/* Cancels a job: queued -> cancelled at once; running -> cancel_requested (the pool kills the
 * worker and finishes it as cancelled); a finished job is left as it is. *out is the job after. */
int jobq_cancel(struct jobq *q, int64_t id, double now, struct jobq_job *out);
/* Calls cb for every running job. */
int jobq_running(struct jobq *q, jobq_job_cb cb, void *arg);
/* Start-up: every job still running (the server died) goes back to queued, its attempt kept
 * counted; cb sees each before it is requeued (to kill a leftover worker and remove its
 * half-written outputs). */
int jobq_recover(struct jobq *q, double now, jobq_job_cb cb, void *arg);
/* The result of (series, profile): 0 and *out, or TP_ENOENT. */
int jobq_result_get(struct jobq *q, const char *series_uid, const char *profile, struct jobq_result *out);
/* Calls cb for every result of a series. */
int jobq_results_of(struct jobq *q, const char *series_uid, int (*cb)(void *arg, const struct jobq_result *r),
                    void *arg);
/* Marks the results of a series computed from instances older than last_instance_at stale. */
int jobq_mark_stale(struct jobq *q, const char *series_uid, double last_instance_at);
/* Appends n access-log rows in one transaction. */
int jobq_log_access(struct jobq *q, const struct jobq_access *v, size_t n);
/* Deletes the access-log rows older than before (Unix s), at most batch rows per transaction
 * (so that the writer is held a few milliseconds at a time), until none is left; *deleted
 * counts them. */
int jobq_prune_access(struct jobq *q, double before, long batch, long *deleted);
/* The number of jobs in each state (indexed by enum jobq_state). */
int jobq_counts(struct jobq *q, int64_t by_state[5]);
/* Read only, for the scheduler's call-peak model: calls cb, in id order, for the access-log rows
 * of result fetches (routes mask and mesh) of a series that answered 200, 202 (not ready yet),
 * 206 or 304 (a 4xx is no call of a result), id > after_id and at >= since, at most
 * limit of them; a non-zero return of cb stops the walk and is returned. */
int jobq_calls_since(struct jobq *q, int64_t after_id, double since, long limit,
                     int (*cb)(void *arg, const struct jobq_call *c), void *arg);
/* NULL is a no-op. */
void jobq_close(struct jobq *q);

/* The SQLite backend on the index database (its schema applied by idx_sqlite_open first). */
int jobq_sqlite_open(const char *path, struct jobq **out, char *err, size_t errlen);

const char *jobq_state_name(enum jobq_state s);   /* "queued", "running", ... */
int jobq_state_parse(const char *s);              /* -1 if unknown */
const char *jobq_class_name(enum jobq_class c);   /* "on-demand" | "auto" */
/* "STAT" | "HIGH" | "ROUTINE" | "MEDIUM" | "LOW" | "" (none): the DICOM defined terms. */
const char *jobq_urgency_name(enum jobq_urgency u);
/* A priority value as DICOM writes it (CS, either of (0040,1003)'s terms, any case, padding
 * spaces ignored) -> its urgency; anything else (empty, unknown term) -> JOBQ_URG_NONE. */
enum jobq_urgency jobq_urgency_parse(const char *s);

#endif
