/* jobq_sqlite: the job queue and results in the index database (see jobq.h).
 *
 * DESIGN. The tables live beside the index's (schema.sql, applied by idx_sqlite_open
 * before this opens), so one backup of index.sqlite holds both. Two connections of its own: a
 * writer with synchronous=FULL (every job transition is flushed at COMMIT: a job acknowledged to
 * a client with 202, or a result committed, survives a power loss) and a reader for the HTTP
 * threads, each behind its own mutex. Job writes are a handful per job, so they do not need the
 * index's group commit; they take SQLite's write lock between the index committer's batches
 * (busy_timeout waits for it). Each write is one BEGIN IMMEDIATE transaction, so a check and the
 * change it decides (the active job looked up and joined, the claim's pick and its update) are
 * atomic against other threads and processes. */
#include "jobq.h"

#include "log.h"
#include "tp_err.h"

#include <pthread.h>
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct jobq_sqlite {
  struct jobq base;
  sqlite3 *w, *r;
  pthread_mutex_t wmu, rmu;
};

#define JOB_COLS                                                                                       \
  "id, series_uid, profile, params, state, class, attempts, created_at, coalesce(started_at, 0), "     \
  "coalesce(finished_at, 0), next_try_at, coalesce(pid, 0), coalesce(exit_status, -1), reason, stage, " \
  "fraction, cancel_requested, degraded, urgency, coalesce(wanted_at, 0)"

static const char *col(sqlite3_stmt *st, int i)
{
  const char *s = (const char *)sqlite3_column_text(st, i);
  return s ? s : "";
}

static void row_job(sqlite3_stmt *st, struct jobq_job *j)
{
  memset(j, 0, sizeof *j);
  j->id = sqlite3_column_int64(st, 0);
  snprintf(j->series_uid, sizeof j->series_uid, "%s", col(st, 1));
  snprintf(j->profile, sizeof j->profile, "%s", col(st, 2));
  snprintf(j->params, sizeof j->params, "%s", col(st, 3));
  int s = jobq_state_parse(col(st, 4));
  j->state = s < 0 ? JOBQ_FAILED : (enum jobq_state)s;
  j->cls = strcmp(col(st, 5), "auto") == 0 ? JOBQ_AUTO : JOBQ_ON_DEMAND;
  j->attempts = sqlite3_column_int(st, 6);
  j->created_at = sqlite3_column_double(st, 7);
  j->started_at = sqlite3_column_double(st, 8);
  j->finished_at = sqlite3_column_double(st, 9);
  j->next_try_at = sqlite3_column_double(st, 10);
  j->pid = (long)sqlite3_column_int64(st, 11);
  j->exit_status = sqlite3_column_int(st, 12);
  snprintf(j->reason, sizeof j->reason, "%s", col(st, 13));
  snprintf(j->stage, sizeof j->stage, "%s", col(st, 14));
  j->fraction = sqlite3_column_double(st, 15);
  j->cancel_requested = sqlite3_column_int(st, 16);
  j->degraded = sqlite3_column_int(st, 17);
  j->urgency = jobq_urgency_parse(col(st, 18));
  j->wanted_at = sqlite3_column_double(st, 19);
}

static int dberr(sqlite3 *db, const char *what)
{
  log_error("jobq", "%s failed error=\"%s\"", what, sqlite3_errmsg(db));
  int e = sqlite3_errcode(db);
  return (e == SQLITE_BUSY || e == SQLITE_LOCKED) ? TP_EDBBUSY : TP_EDB;
}

static int exec(sqlite3 *db, const char *sql)
{
  return sqlite3_exec(db, sql, NULL, NULL, NULL) == SQLITE_OK ? 0 : dberr(db, sql);
}

/* Prepares sql on db (a statement per call: job operations are rare, and this keeps each
 * function self-contained). */
static sqlite3_stmt *prep(sqlite3 *db, const char *sql)
{
  sqlite3_stmt *st = NULL;
  if (sqlite3_prepare_v2(db, sql, -1, &st, NULL) != SQLITE_OK) {
    dberr(db, sql);
    return NULL;
  }
  return st;
}

static int begin(struct jobq_sqlite *x)
{
  pthread_mutex_lock(&x->wmu);
  int rc = exec(x->w, "BEGIN IMMEDIATE");
  if (rc) pthread_mutex_unlock(&x->wmu);
  return rc;
}

/* Commits (rc == 0) or rolls back, and releases the writer. */
static int end(struct jobq_sqlite *x, int rc)
{
  if (!rc) rc = exec(x->w, "COMMIT");
  if (rc) sqlite3_exec(x->w, "ROLLBACK", NULL, NULL, NULL);
  pthread_mutex_unlock(&x->wmu);
  return rc;
}

/* One job by id on db (the caller holds its mutex). */
static int get_on(sqlite3 *db, int64_t id, struct jobq_job *out)
{
  sqlite3_stmt *st = prep(db, "SELECT " JOB_COLS " FROM jobs WHERE id = ?1");
  if (!st) return TP_EDB;
  sqlite3_bind_int64(st, 1, id);
  int rc = sqlite3_step(st), ret = TP_EDB;
  if (rc == SQLITE_ROW) {
    row_job(st, out);
    ret = 0;
  } else if (rc == SQLITE_DONE) {
    ret = TP_ENOENT;
  }
  sqlite3_finalize(st);
  return ret;
}

static int sq_enqueue(struct jobq *q, const char *series_uid, const char *profile, const char *params,
                      enum jobq_class cls, double now, struct jobq_job *out, int *created)
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  *created = 0;
  int rc = begin(x);
  if (rc) return rc;
  sqlite3_stmt *st = prep(x->w, "SELECT id, class FROM jobs WHERE series_uid = ?1 AND profile = ?2 AND "
                                "params = ?3 AND state IN ('queued', 'running')");
  int64_t id = 0;
  int is_auto = 0;
  if (!st) { rc = TP_EDB; goto out; }
  sqlite3_bind_text(st, 1, series_uid, -1, SQLITE_STATIC);
  sqlite3_bind_text(st, 2, profile, -1, SQLITE_STATIC);
  sqlite3_bind_text(st, 3, params, -1, SQLITE_STATIC);
  int s = sqlite3_step(st);
  if (s == SQLITE_ROW) {
    id = sqlite3_column_int64(st, 0);
    is_auto = strcmp(col(st, 1), "auto") == 0;
  } else if (s != SQLITE_DONE) {
    rc = dberr(x->w, "enqueue lookup");
  }
  sqlite3_finalize(st);
  if (rc) goto out;
  if (id && is_auto && cls == JOBQ_ON_DEMAND) {
    /* a client waits for it now: it goes before the automatic work */
    st = prep(x->w, "UPDATE jobs SET class = 'on-demand' WHERE id = ?1");
    if (!st) { rc = TP_EDB; goto out; }
    sqlite3_bind_int64(st, 1, id);
    if (sqlite3_step(st) != SQLITE_DONE) rc = dberr(x->w, "enqueue raise");
    sqlite3_finalize(st);
  } else if (!id) {
    /* the job takes its series' urgency and requested time as the index holds them now (schema 6) */
    st = prep(x->w, "INSERT INTO jobs(series_uid, profile, params, class, created_at, urgency, wanted_at) "
                    "SELECT ?1, ?2, ?3, ?4, ?5, coalesce(s.urgency, ''), s.wanted_at FROM (SELECT 1) "
                    "LEFT JOIN series s ON s.series_uid = ?1");
    if (!st) { rc = TP_EDB; goto out; }
    sqlite3_bind_text(st, 1, series_uid, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 2, profile, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 3, params, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 4, jobq_class_name(cls), -1, SQLITE_STATIC);
    sqlite3_bind_double(st, 5, now);
    if (sqlite3_step(st) != SQLITE_DONE) rc = dberr(x->w, "enqueue insert");
    else {
      id = sqlite3_last_insert_rowid(x->w);
      *created = 1;
    }
    sqlite3_finalize(st);
  }
  if (!rc) rc = get_on(x->w, id, out);
out:
  return end(x, rc);
}

static int sq_get(struct jobq *q, int64_t id, struct jobq_job *out)
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  pthread_mutex_lock(&x->rmu);
  int rc = get_on(x->r, id, out);
  pthread_mutex_unlock(&x->rmu);
  return rc;
}

/* Runs a SELECT of JOB_COLS on the reader and calls cb per row, after copying the rows out (so
 * that cb may call the queue). */
static int each_job(struct jobq_sqlite *x, sqlite3 *db, pthread_mutex_t *mu, sqlite3_stmt *st, jobq_job_cb cb,
                    void *arg)
{
  struct jobq_job *v = NULL;
  size_t n = 0, cap = 0;
  int ret = 0, rc;
  (void)x;
  while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
    if (n == cap) {
      size_t nc = cap ? cap * 2 : 16;
      struct jobq_job *p = realloc(v, nc * sizeof *p);
      if (!p) { ret = TP_ENOMEM; break; }
      v = p;
      cap = nc;
    }
    row_job(st, &v[n++]);
  }
  if (!ret && rc != SQLITE_DONE) ret = dberr(db, "job list");
  sqlite3_finalize(st);
  if (mu) pthread_mutex_unlock(mu);
  for (size_t i = 0; i < n && !ret; i++) ret = cb(arg, &v[i]);
  free(v);
  return ret;
}

static int sq_list(struct jobq *q, int state, const char *series_uid, long limit, jobq_job_cb cb, void *arg)
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  pthread_mutex_lock(&x->rmu);
  sqlite3_stmt *st = prep(x->r, "SELECT " JOB_COLS " FROM jobs WHERE (?1 IS NULL OR state = ?1) AND "
                                "(?2 IS NULL OR series_uid = ?2) ORDER BY id DESC LIMIT ?3");
  if (!st) { pthread_mutex_unlock(&x->rmu); return TP_EDB; }
  if (state >= 0) sqlite3_bind_text(st, 1, jobq_state_name((enum jobq_state)state), -1, SQLITE_STATIC);
  if (series_uid) sqlite3_bind_text(st, 2, series_uid, -1, SQLITE_STATIC);
  sqlite3_bind_int64(st, 3, limit > 0 ? limit : 100);
  return each_job(x, x->r, &x->rmu, st, cb, arg);
}

static int sq_running(struct jobq *q, jobq_job_cb cb, void *arg)
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  pthread_mutex_lock(&x->rmu);
  sqlite3_stmt *st = prep(x->r, "SELECT " JOB_COLS " FROM jobs WHERE state = 'running' ORDER BY id");
  if (!st) { pthread_mutex_unlock(&x->rmu); return TP_EDB; }
  return each_job(x, x->r, &x->rmu, st, cb, arg);
}

#define CLAIM_MAX 256  /* candidates handed to the scheduler's pick in one claim */

/* Eligible: queued, its retry time come, its series stable (a job of a series still receiving waits
 * for its last instance), and no running job of the same (series, profile): they share the output
 * directory. */
#define CLAIMABLE                                                                                       \
  "state = 'queued' AND next_try_at <= ?1 AND EXISTS (SELECT 1 FROM series s WHERE s.series_uid = "     \
  "jobs.series_uid AND s.state = 'stable') AND NOT EXISTS (SELECT 1 FROM jobs r WHERE r.state = "       \
  "'running' AND r.series_uid = jobs.series_uid AND r.profile = jobs.profile)"

/* The candidates are read on the reader connection, without the write lock: the pool claims twice a
 * second, and an idle or full pool must not take SQLite's write lock from the index's committer each
 * time. Only a pick is then made running, in a write transaction that checks it is still
 * eligible (another claimer, or a cancel, may have come first: TP_ENOENT, the next tick tries again). */
static int sq_claim(struct jobq *q, double now, int (*pick)(void *, const struct jobq_job *, size_t), void *pick_arg,
                    struct jobq_job *out)
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  struct jobq_job *v = malloc(CLAIM_MAX * sizeof *v);
  size_t n = 0;
  int rc = 0;
  if (!v) return TP_ENOMEM;
  pthread_mutex_lock(&x->rmu);
  /* on-demand first: a queue longer than CLAIM_MAX must not hide a job a client waits for; then
   * the oldest, and, past CLAIM_MAX / 2, the newest auto jobs too: a policy that starts the newest
   * (sched.h's equal-slack rule) must see them in a long queue */
  static const char *const sql[2] = {
    "SELECT " JOB_COLS " FROM jobs WHERE " CLAIMABLE " ORDER BY class = 'on-demand' DESC, created_at, id LIMIT ?2",
    "SELECT " JOB_COLS " FROM jobs WHERE " CLAIMABLE " AND class = 'auto' ORDER BY created_at DESC, id DESC LIMIT ?2"};
  for (int k = 0; k < 2 && !rc && n == (size_t)(k ? CLAIM_MAX / 2 : 0); k++) {
    sqlite3_stmt *st = prep(x->r, sql[k]);
    if (!st) { rc = TP_EDB; break; }
    sqlite3_bind_double(st, 1, now);
    sqlite3_bind_int(st, 2, k ? CLAIM_MAX / 2 : CLAIM_MAX / 2 + 1);
    size_t n0 = n;
    int s = SQLITE_DONE;
    while (n < CLAIM_MAX && (s = sqlite3_step(st)) == SQLITE_ROW) {
      row_job(st, &v[n]);
      int dup = 0;
      for (size_t i = 0; k && i < n0 && !dup; i++) dup = v[i].id == v[n].id;
      if (!dup) n++;
    }
    if (n < CLAIM_MAX && s != SQLITE_DONE) rc = dberr(x->r, "claim candidates");
    sqlite3_finalize(st);
    if (!k && n > CLAIM_MAX / 2) n = CLAIM_MAX / 2;   /* more than half: the rest from the newest */
  }
  pthread_mutex_unlock(&x->rmu);
  int i = !rc && n ? pick(pick_arg, v, n) : -1;
  if (rc || i < 0 || (size_t)i >= n) {
    free(v);
    return rc ? rc : TP_ENOENT;
  }
  int64_t id = v[i].id;
  free(v);
  if ((rc = begin(x))) return rc;
  sqlite3_stmt *st = prep(x->w, "UPDATE jobs SET state = 'running', attempts = attempts + 1, started_at = ?1, "
                  "finished_at = NULL, stage = '', fraction = 0, pid = NULL, "
                  "input_last_at = (SELECT last_instance_at FROM series WHERE series_uid = jobs.series_uid) "
                  "WHERE id = ?3 AND " CLAIMABLE);
  if (!st) rc = TP_EDB;
  else {
    sqlite3_bind_double(st, 1, now);
    sqlite3_bind_int64(st, 3, id);
    if (sqlite3_step(st) != SQLITE_DONE) rc = dberr(x->w, "claim");
    else if (sqlite3_changes(x->w) != 1) rc = TP_ENOENT;
    sqlite3_finalize(st);
  }
  if (!rc) rc = get_on(x->w, id, out);
  return end(x, rc);
}

/* One UPDATE of a job by id (?1) with up to three more bound values; TP_ENOENT if no row. */
static int update1(struct jobq_sqlite *x, const char *sql, int64_t id, int durable,
                   void (*bind)(sqlite3_stmt *, const void *), const void *arg)
{
  int rc = durable ? begin(x) : (pthread_mutex_lock(&x->wmu), 0);
  if (rc) return rc;
  sqlite3_stmt *st = prep(x->w, sql);
  if (!st) rc = TP_EDB;
  else {
    sqlite3_bind_int64(st, 1, id);
    if (bind) bind(st, arg);
    if (sqlite3_step(st) != SQLITE_DONE) rc = dberr(x->w, "job update");
    else if (sqlite3_changes(x->w) == 0) rc = TP_ENOENT;
    sqlite3_finalize(st);
  }
  if (durable) return end(x, rc);
  pthread_mutex_unlock(&x->wmu);
  return rc;
}

static void bind_pid(sqlite3_stmt *st, const void *a) { sqlite3_bind_int64(st, 2, *(const long *)a); }

static int sq_set_pid(struct jobq *q, int64_t id, long pid)
{
  return update1((struct jobq_sqlite *)q, "UPDATE jobs SET pid = ?2 WHERE id = ?1", id, 1, bind_pid, &pid);
}

struct prog { const char *stage; double fraction; };
static void bind_prog(sqlite3_stmt *st, const void *a)
{
  const struct prog *p = a;
  sqlite3_bind_text(st, 2, p->stage, -1, SQLITE_STATIC);
  sqlite3_bind_double(st, 3, p->fraction);
}

static int sq_progress(struct jobq *q, int64_t id, const char *stage, double fraction)
{
  struct prog p = {stage ? stage : "", fraction};
  /* autocommit: a statement of its own (synchronous=FULL still flushes it; it is rare) */
  return update1((struct jobq_sqlite *)q, "UPDATE jobs SET stage = ?2, fraction = ?3 WHERE id = ?1 AND state = 'running'",
                 id, 0, bind_prog, &p);
}

static int put_result(struct jobq_sqlite *x, int64_t id, double now, const struct jobq_result *r)
{
  int rc = 0;
  sqlite3_stmt *st = prep(x->w, "INSERT INTO results(series_uid, profile, job_id, params, created_at, input_last_at, "
                                "stale, degraded) SELECT series_uid, profile, id, params, ?2, coalesce(input_last_at, 0), "
                                "0, ?3 FROM jobs WHERE id = ?1 ON CONFLICT(series_uid, profile) DO UPDATE SET "
                                "job_id = excluded.job_id, params = excluded.params, created_at = excluded.created_at, "
                                "input_last_at = excluded.input_last_at, stale = 0, degraded = excluded.degraded");
  if (!st) return TP_EDB;
  sqlite3_bind_int64(st, 1, id);
  sqlite3_bind_double(st, 2, now);
  sqlite3_bind_int(st, 3, r->degraded);
  if (sqlite3_step(st) != SQLITE_DONE) rc = dberr(x->w, "result");
  sqlite3_finalize(st);
  if (rc) return rc;
  st = prep(x->w, "DELETE FROM result_files WHERE series_uid = ?1 AND profile = ?2");
  if (!st) return TP_EDB;
  sqlite3_bind_text(st, 1, r->series_uid, -1, SQLITE_STATIC);
  sqlite3_bind_text(st, 2, r->profile, -1, SQLITE_STATIC);
  if (sqlite3_step(st) != SQLITE_DONE) rc = dberr(x->w, "result files");
  sqlite3_finalize(st);
  for (int i = 0; !rc && i < r->nfiles && i < 4; i++) {
    const struct jobq_file *f = &r->files[i];
    st = prep(x->w, "INSERT INTO result_files(series_uid, profile, kind, path, size, hash) VALUES(?1, ?2, ?3, ?4, ?5, ?6)");
    if (!st) return TP_EDB;
    sqlite3_bind_text(st, 1, r->series_uid, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 2, r->profile, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 3, f->kind, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 4, f->path, -1, SQLITE_STATIC);
    sqlite3_bind_int64(st, 5, f->size);
    sqlite3_bind_text(st, 6, f->hash, -1, SQLITE_STATIC);
    if (sqlite3_step(st) != SQLITE_DONE) rc = dberr(x->w, "result file");
    sqlite3_finalize(st);
  }
  return rc;
}

static int sq_finish(struct jobq *q, int64_t id, enum jobq_state state, int exit_status, const char *reason, double now,
                     const struct jobq_result *result)
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  int rc = begin(x);
  if (rc) return rc;
  sqlite3_stmt *st = prep(x->w, "UPDATE jobs SET state = ?2, exit_status = ?3, reason = ?4, finished_at = ?5, pid = NULL, "
                                "fraction = CASE WHEN ?2 = 'done' THEN 1 ELSE fraction END, degraded = ?6 "
                                "WHERE id = ?1 AND state IN ('running', 'queued')");
  if (!st) { rc = TP_EDB; goto out; }
  sqlite3_bind_int64(st, 1, id);
  sqlite3_bind_text(st, 2, jobq_state_name(state), -1, SQLITE_STATIC);
  sqlite3_bind_int(st, 3, exit_status);
  sqlite3_bind_text(st, 4, reason ? reason : "", -1, SQLITE_STATIC);
  sqlite3_bind_double(st, 5, now);
  sqlite3_bind_int(st, 6, result ? result->degraded : 0);
  if (sqlite3_step(st) != SQLITE_DONE) rc = dberr(x->w, "finish");
  else if (sqlite3_changes(x->w) != 1) rc = TP_ENOENT;
  sqlite3_finalize(st);
  if (!rc && state == JOBQ_DONE && result) rc = put_result(x, id, now, result);
out:
  return end(x, rc);
}

struct retry { int exit_status; const char *reason; double next; int uncount; };
static void bind_retry(sqlite3_stmt *st, const void *a)
{
  const struct retry *r = a;
  sqlite3_bind_int(st, 2, r->exit_status);
  sqlite3_bind_text(st, 3, r->reason ? r->reason : "", -1, SQLITE_STATIC);
  sqlite3_bind_double(st, 4, r->next);
  sqlite3_bind_int(st, 5, r->uncount);
}

static int sq_retry(struct jobq *q, int64_t id, int exit_status, const char *reason, double next_try_at, int uncount)
{
  struct retry r = {exit_status, reason, next_try_at, uncount};
  return update1((struct jobq_sqlite *)q,
                 "UPDATE jobs SET state = 'queued', exit_status = ?2, reason = ?3, next_try_at = ?4, pid = NULL, "
                 "attempts = max(attempts - ?5, 0), stage = '', fraction = 0 WHERE id = ?1 AND state = 'running'",
                 id, 1, bind_retry, &r);
}

static int sq_cancel(struct jobq *q, int64_t id, double now, struct jobq_job *out)
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  int rc = begin(x);
  if (rc) return rc;
  sqlite3_stmt *st = prep(x->w, "UPDATE jobs SET state = CASE state WHEN 'queued' THEN 'cancelled' ELSE state END, "
                                "finished_at = CASE state WHEN 'queued' THEN ?2 ELSE finished_at END, "
                                "reason = CASE state WHEN 'queued' THEN 'cancelled by request' ELSE reason END, "
                                "cancel_requested = CASE state WHEN 'running' THEN 1 ELSE cancel_requested END "
                                "WHERE id = ?1");
  if (!st) { rc = TP_EDB; goto out; }
  sqlite3_bind_int64(st, 1, id);
  sqlite3_bind_double(st, 2, now);
  if (sqlite3_step(st) != SQLITE_DONE) rc = dberr(x->w, "cancel");
  else if (sqlite3_changes(x->w) != 1) rc = TP_ENOENT;
  sqlite3_finalize(st);
  if (!rc) rc = get_on(x->w, id, out);
out:
  return end(x, rc);
}

static int sq_recover(struct jobq *q, double now, jobq_job_cb cb, void *arg)
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  int rc = sq_running(q, cb, arg);
  if (rc) return rc;
  /* the attempt that was running stays counted; a cancel asked for before the crash is done now */
  pthread_mutex_lock(&x->wmu);
  sqlite3_stmt *st = prep(x->w, "UPDATE jobs SET state = CASE cancel_requested WHEN 1 THEN 'cancelled' ELSE 'queued' END, "
                                "finished_at = CASE cancel_requested WHEN 1 THEN ?1 ELSE NULL END, pid = NULL, "
                                "stage = '', fraction = 0, reason = CASE cancel_requested WHEN 1 THEN 'cancelled by request' "
                                "ELSE 'interrupted: the server stopped while it ran' END WHERE state = 'running'");
  if (!st) rc = TP_EDB;
  else {
    sqlite3_bind_double(st, 1, now);
    if (sqlite3_step(st) != SQLITE_DONE) rc = dberr(x->w, "recover");
    sqlite3_finalize(st);
  }
  pthread_mutex_unlock(&x->wmu);
  return rc;
}

/* Reads the result rows of a series (one profile, or all when profile is NULL) into v. A result is
 * stale if flagged or if the series got an instance after the one it was computed from. */
static int read_results(struct jobq_sqlite *x, const char *series_uid, const char *profile, struct jobq_result **out,
                        size_t *n)
{
  struct jobq_result *v = NULL;
  size_t cap = 0;
  *n = 0;
  int ret = 0, rc;
  pthread_mutex_lock(&x->rmu);
  sqlite3_stmt *st = prep(x->r, "SELECT r.series_uid, r.profile, r.job_id, r.created_at, r.input_last_at, "
                                "r.stale OR coalesce(s.last_instance_at > r.input_last_at, 0), r.degraded, r.params "
                                "FROM results r LEFT JOIN series s ON s.series_uid = r.series_uid "
                                "WHERE r.series_uid = ?1 AND (?2 IS NULL OR r.profile = ?2) ORDER BY r.profile");
  if (!st) { pthread_mutex_unlock(&x->rmu); return TP_EDB; }
  sqlite3_bind_text(st, 1, series_uid, -1, SQLITE_STATIC);
  if (profile) sqlite3_bind_text(st, 2, profile, -1, SQLITE_STATIC);
  while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
    if (*n == cap) {
      size_t nc = cap ? cap * 2 : 4;
      struct jobq_result *p = realloc(v, nc * sizeof *p);
      if (!p) { ret = TP_ENOMEM; break; }
      v = p;
      cap = nc;
    }
    struct jobq_result *r = &v[(*n)++];
    memset(r, 0, sizeof *r);
    snprintf(r->series_uid, sizeof r->series_uid, "%s", col(st, 0));
    snprintf(r->profile, sizeof r->profile, "%s", col(st, 1));
    r->job_id = sqlite3_column_int64(st, 2);
    r->created_at = sqlite3_column_double(st, 3);
    r->input_last_at = sqlite3_column_double(st, 4);
    r->stale = sqlite3_column_int(st, 5) != 0;
    r->degraded = sqlite3_column_int(st, 6);
    snprintf(r->params, sizeof r->params, "%s", col(st, 7));
  }
  if (!ret && rc != SQLITE_DONE) ret = dberr(x->r, "results");
  sqlite3_finalize(st);
  for (size_t i = 0; !ret && i < *n; i++) {
    struct jobq_result *r = &v[i];
    st = prep(x->r, "SELECT kind, path, size, hash FROM result_files WHERE series_uid = ?1 AND profile = ?2 ORDER BY kind");
    if (!st) { ret = TP_EDB; break; }
    sqlite3_bind_text(st, 1, r->series_uid, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 2, r->profile, -1, SQLITE_STATIC);
    while ((rc = sqlite3_step(st)) == SQLITE_ROW && r->nfiles < 4) {
      struct jobq_file *f = &r->files[r->nfiles++];
      snprintf(f->kind, sizeof f->kind, "%s", col(st, 0));
      snprintf(f->path, sizeof f->path, "%s", col(st, 1));
      f->size = sqlite3_column_int64(st, 2);
      snprintf(f->hash, sizeof f->hash, "%s", col(st, 3));
    }
    if (rc != SQLITE_DONE && rc != SQLITE_ROW) ret = dberr(x->r, "result files");
    sqlite3_finalize(st);
  }
  pthread_mutex_unlock(&x->rmu);
  if (ret) { free(v); v = NULL; *n = 0; }
  *out = v;
  return ret;
}

static int sq_result_get(struct jobq *q, const char *series_uid, const char *profile, struct jobq_result *out)
{
  struct jobq_result *v;
  size_t n;
  int rc = read_results((struct jobq_sqlite *)q, series_uid, profile, &v, &n);
  if (rc) return rc;
  if (n) *out = v[0];
  free(v);
  return n ? 0 : TP_ENOENT;
}

static int sq_results_of(struct jobq *q, const char *series_uid, int (*cb)(void *, const struct jobq_result *), void *arg)
{
  struct jobq_result *v;
  size_t n;
  int rc = read_results((struct jobq_sqlite *)q, series_uid, NULL, &v, &n);
  for (size_t i = 0; !rc && i < n; i++) rc = cb(arg, &v[i]);
  free(v);
  return rc;
}

static int sq_mark_stale(struct jobq *q, const char *series_uid, double last_instance_at)
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  int rc = begin(x);
  if (rc) return rc;
  sqlite3_stmt *st = prep(x->w, "UPDATE results SET stale = 1 WHERE series_uid = ?1 AND input_last_at < ?2");
  if (!st) rc = TP_EDB;
  else {
    sqlite3_bind_text(st, 1, series_uid, -1, SQLITE_STATIC);
    sqlite3_bind_double(st, 2, last_instance_at);
    if (sqlite3_step(st) != SQLITE_DONE) rc = dberr(x->w, "mark stale");
    sqlite3_finalize(st);
  }
  return end(x, rc);
}

static int sq_log_access(struct jobq *q, const struct jobq_access *v, size_t n)
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  if (!n) return 0;
  int rc = begin(x);
  if (rc) return rc;
  sqlite3_stmt *st = prep(x->w, "INSERT INTO access_log(at, route, series_uid, profile, requester, status, bytes, "
                                "latency_ms, token_name) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)");
  if (!st) rc = TP_EDB;
  for (size_t i = 0; !rc && i < n; i++) {
    const struct jobq_access *a = &v[i];
    sqlite3_bind_double(st, 1, a->at);
    sqlite3_bind_text(st, 2, a->route, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 3, a->series_uid, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 4, a->profile, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 5, a->requester, -1, SQLITE_STATIC);
    sqlite3_bind_int(st, 6, a->status);
    sqlite3_bind_int64(st, 7, a->bytes);
    sqlite3_bind_double(st, 8, a->latency_ms);
    sqlite3_bind_text(st, 9, a->token_name, -1, SQLITE_STATIC);
    if (sqlite3_step(st) != SQLITE_DONE) rc = dberr(x->w, "access log");
    sqlite3_reset(st);
  }
  sqlite3_finalize(st);
  return end(x, rc);
}

/* Batches by rowid through the access_log_at index: each DELETE is its own short transaction,
 * so the index committer and the job writes get the lock between batches. */
static int sq_prune_access(struct jobq *q, double before, long batch, long *deleted)
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  *deleted = 0;
  if (batch < 1) batch = 1;
  for (;;) {
    int rc = begin(x);
    if (rc) return rc;
    sqlite3_stmt *st = prep(x->w, "DELETE FROM access_log WHERE id IN (SELECT id FROM access_log WHERE at < ?1 "
                                  "ORDER BY at LIMIT ?2)");
    long n = 0;
    if (!st) rc = TP_EDB;
    else {
      sqlite3_bind_double(st, 1, before);
      sqlite3_bind_int64(st, 2, batch);
      if (sqlite3_step(st) != SQLITE_DONE) rc = dberr(x->w, "access log prune");
      else n = (long)sqlite3_changes(x->w);
      sqlite3_finalize(st);
    }
    if ((rc = end(x, rc))) return rc;
    *deleted += n;
    if (n < batch) return 0;
  }
}

/* Reads only the columns it needs (the log's writer may add others). */
static int sq_calls_since(struct jobq *q, int64_t after_id, double since, long limit,
                          int (*cb)(void *, const struct jobq_call *), void *arg)
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  pthread_mutex_lock(&x->rmu);
  sqlite3_stmt *st = prep(x->r, "SELECT id, at, series_uid, requester, status FROM access_log WHERE id > ?1 AND "
                                "at >= ?2 AND route IN ('mask', 'mesh') AND series_uid != '' AND status IN (200, 202, 206, 304) "
                                "ORDER BY id LIMIT ?3");
  int rc = st ? 0 : TP_EDB, s = SQLITE_DONE;
  if (st) {
    sqlite3_bind_int64(st, 1, after_id);
    sqlite3_bind_double(st, 2, since);
    sqlite3_bind_int64(st, 3, limit);
    while (!rc && (s = sqlite3_step(st)) == SQLITE_ROW) {
      struct jobq_call c;
      c.id = sqlite3_column_int64(st, 0);
      c.at = sqlite3_column_double(st, 1);
      snprintf(c.series_uid, sizeof c.series_uid, "%s", col(st, 2));
      snprintf(c.requester, sizeof c.requester, "%s", col(st, 3));
      c.status = sqlite3_column_int(st, 4);
      rc = cb(arg, &c);
    }
    if (!rc && s != SQLITE_DONE && s != SQLITE_ROW) rc = dberr(x->r, "access log read");
    sqlite3_finalize(st);
  }
  pthread_mutex_unlock(&x->rmu);
  return rc;
}

static int sq_counts(struct jobq *q, int64_t by_state[5])
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  for (int i = 0; i < 5; i++) by_state[i] = 0;
  pthread_mutex_lock(&x->rmu);
  sqlite3_stmt *st = prep(x->r, "SELECT state, count(*) FROM jobs GROUP BY state");
  int rc = st ? 0 : TP_EDB, s;
  while (st && (s = sqlite3_step(st)) == SQLITE_ROW) {
    int k = jobq_state_parse(col(st, 0));
    if (k >= 0) by_state[k] = sqlite3_column_int64(st, 1);
  }
  if (st && s != SQLITE_DONE) rc = dberr(x->r, "job counts");
  sqlite3_finalize(st);
  pthread_mutex_unlock(&x->rmu);
  return rc;
}

static void sq_close(struct jobq *q)
{
  struct jobq_sqlite *x = (struct jobq_sqlite *)q;
  sqlite3_close(x->r);
  sqlite3_close(x->w);
  pthread_mutex_destroy(&x->wmu);
  pthread_mutex_destroy(&x->rmu);
  free(x);
}

static const struct jobq_ops sqlite_ops = {
  .name = "sqlite",
  .enqueue = sq_enqueue,
  .get = sq_get,
  .list = sq_list,
  .claim = sq_claim,
  .set_pid = sq_set_pid,
  .progress = sq_progress,
  .finish = sq_finish,
  .retry = sq_retry,
  .cancel = sq_cancel,
  .running = sq_running,
  .recover = sq_recover,
  .result_get = sq_result_get,
  .results_of = sq_results_of,
  .mark_stale = sq_mark_stale,
  .log_access = sq_log_access,
  .prune_access = sq_prune_access,
  .counts = sq_counts,
  .calls_since = sq_calls_since,
  .close = sq_close,
};

static int open_conn(const char *path, sqlite3 **db, char *err, size_t errlen)
{
  if (sqlite3_open_v2(path, db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX, NULL) != SQLITE_OK) {
    snprintf(err, errlen, "%s: %s", path, *db ? sqlite3_errmsg(*db) : "cannot open");
    return TP_EDB;
  }
  sqlite3_busy_timeout(*db, 10000);
  const char *pragmas[] = {"PRAGMA journal_mode=WAL", "PRAGMA synchronous=FULL", "PRAGMA foreign_keys=ON"};
  for (size_t i = 0; i < 3; i++)
    if (sqlite3_exec(*db, pragmas[i], NULL, NULL, NULL) != SQLITE_OK) {
      snprintf(err, errlen, "%s: %s: %s", path, pragmas[i], sqlite3_errmsg(*db));
      return TP_EDB;
    }
  return 0;
}

int jobq_sqlite_open(const char *path, struct jobq **out, char *err, size_t errlen)
{
  *out = NULL;
  struct jobq_sqlite *x = calloc(1, sizeof *x);
  if (!x) return TP_ENOMEM;
  x->base.ops = &sqlite_ops;
  pthread_mutex_init(&x->wmu, NULL);
  pthread_mutex_init(&x->rmu, NULL);
  int rc = open_conn(path, &x->w, err, errlen);
  if (!rc) rc = open_conn(path, &x->r, err, errlen);
  if (!rc) {
    /* the tables must be there: idx_sqlite_open applies the schema */
    sqlite3_stmt *st = prep(x->r, "SELECT count(*) FROM jobs");
    if (!st || sqlite3_step(st) != SQLITE_ROW) {
      snprintf(err, errlen, "%s: no jobs table (schema older than version 4?)", path);
      rc = TP_EDB;
    }
    sqlite3_finalize(st);
  }
  if (rc) goto fail;
  *out = &x->base;
  return 0;
fail:
  sq_close(&x->base);
  return rc;
}
