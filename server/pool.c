/* pool: worker processes on the libuv loop (see pool.h).
 *
 * DESIGN. One slot per concurrent job. A slot's life: claim (jobq_claim through sched_pick) ->
 * spec written to DATA/tmp/job-<id>.json -> uv_spawn (UV_PROCESS_DETACHED: the worker leads its
 * own process group, so a kill reaches anything it started) with stdout and stderr on pipes ->
 * event lines parsed as they come (progress into the job row at most once a second per job;
 * the result or error line kept) -> the process exited and both pipes closed -> the end:
 *   - exit 0 with a result line: the files are checked (each named file under the output
 *     directory, regular, with the size and XXH3-128 the worker reported) on libuv's thread
 *     pool, and the job and its result row are committed in one transaction;
 *   - a non-zero exit: the code behind the exit status (proto/errors.def) decides: an input
 *     error (tp_err_retryable() == 0) fails the job at once with the worker's message; anything
 *     else, and a signal, a time-out or a run without a result line, is retried after
 *     job_retry_s * 2^(attempt-1) seconds until job_max_attempts runs, then failed with the reason;
 *   - a line that is not the protocol (proto/wevent.h) kills the worker and fails the job (a
 *     worker that prints garbage is broken, not unlucky: no retry);
 *   - a cancel (DELETE, seen by the tick as cancel_requested) kills the group: cancelled.
 * On every end but success the worker's temporaries (names beginning with '.' in the output
 * directory) are removed; the finished files of an earlier result are never touched.
 * The worker sets PR_SET_PDEATHSIG(SIGKILL): if tetrapacsd dies, its workers die with it and
 * never write beside the retry of the next start; pool_start's recovery also kills a worker
 * whose pid and command line match a job left running, in case it outlived its parent.
 * Queue writes from the loop thread: they are a few per job (claim, pid, progress, end) and
 * short; the loop serves no request of its own (DICOM and HTTP have their threads), so a
 * millisecond there delays only the next event line. The end of a successful job, which reads
 * every output back for its hash, runs on the thread pool. */
#include "pool.h"

#include "jobspec.h"
#include "log.h"
#include "metrics.h"
#include "sched.h"
#include "tp_err.h"
#include "uid.h"
#include "wevent.h"

#include <cjson/cJSON.h>
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <unistd.h>

#define TICK_MS 500            /* claims, cancels; pool_kick claims at once */
#define PROGRESS_EVERY_S 1.0   /* progress written to the job row at most this often */

struct slot {
  struct pool *p;
  int busy;                    /* a job is in this slot (from claim to the end's commit) */
  struct jobq_job job;
  uv_process_t proc;
  uv_pipe_t out, err;
  uv_timer_t timer;            /* the job's time limit */
  int handles;                 /* open handles of this run (proc, out, err, timer) */
  int exited, term_signal;
  int64_t exit_status;
  int timed_out, cancelled, stop_killed, protocol_error;
  char why[512];               /* protocol error or stderr's last line */
  char *line;                  /* stdout bytes not yet ended by a newline */
  size_t len, cap;
  char eline[1024];            /* stderr, for the log */
  size_t elen;
  struct wevent result, error;
  int have_result, have_error;
  double progress_at;          /* when progress was last written */
  char stage[32];
  double fraction;
  char spec_path[PATH_MAX];
  char out_dir[PATH_MAX];      /* absolute */
  char out_rel[200];           /* results/<series>/<profile> */
  uv_work_t work;              /* the end of a successful run */
  int commit_rc;
  char commit_why[512];
};

struct pool {
  uv_loop_t *loop;
  struct pool_env env;
  char worker[PATH_MAX];
  char root[PATH_MAX];         /* the data directory, absolute */
  int nslots;
  struct slot *slots;
  uv_timer_t tick, grace;
  uv_async_t kick;
  pthread_mutex_t kick_mu;     /* pool_kick (any thread) against the kick handle's close */
  int kick_open;
  int handles;                 /* tick, grace, kick while open */
  int stopping;
  void (*done)(void *);
  void *done_arg;
};

static double now_s(void)
{
  struct timeval tv;
  gettimeofday(&tv, NULL);
  return (double)tv.tv_sec + tv.tv_usec / 1e6;
}

int pool_worker_path(const struct cfg *cfg, char *buf, size_t n)
{
  return cfg_path_beside_self(cfg->worker_path, "tetrapacs-worker", buf, n);
}

int pool_busy(const struct pool *p)
{
  int n = 0;
  for (int i = 0; i < p->nslots; i++) n += p->slots[i].busy;
  return n;
}

/* Removes the temporaries of a run: the entries of the output directory whose names begin with
 * '.' (the worker writes under such names and renames into place only when every stage is done). */
static void remove_temporaries(const char *dir)
{
  DIR *d = opendir(dir);
  if (!d) return;
  struct dirent *e;
  while ((e = readdir(d))) {
    if (e->d_name[0] != '.' || !strcmp(e->d_name, ".") || !strcmp(e->d_name, "..")) continue;
    if (unlinkat(dirfd(d), e->d_name, 0) == 0) log_info("pool", "removed a half-written output dir=%s name=%s", dir, e->d_name);
  }
  closedir(d);
}

static int out_dirs(const struct pool *p, const struct jobq_job *j, char *abs, size_t an, char *rel, size_t rn)
{
  if (!uid_valid(j->series_uid) || !jobspec_profile_known(j->profile)) return TP_EPATH;
  if (snprintf(rel, rn, "results/%s/%s", j->series_uid, j->profile) >= (int)rn) return TP_EPATH;
  if (snprintf(abs, an, "%s/%s", p->root, rel) >= (int)an) return TP_EPATH;
  return 0;
}

/* ---- the spec ---- */

struct files_acc { char dir[PATH_MAX]; char **names; size_t n, cap; int rc; };

static int add_file(void *arg, const char *path)
{
  struct files_acc *a = arg;
  const char *slash = strrchr(path, '/');
  if (!slash || strncmp(path, "dicom/", 6) != 0) return a->rc = TP_EPATH;
  size_t dl = (size_t)(slash - path);
  if (!a->dir[0]) {
    if (dl >= sizeof a->dir) return a->rc = TP_EPATH;
    memcpy(a->dir, path, dl);
    a->dir[dl] = 0;
  } else if (strlen(a->dir) != dl || strncmp(a->dir, path, dl) != 0) {
    return a->rc = TP_ESERIES;  /* one series is one directory of the store */
  }
  if (a->n == a->cap) {
    size_t nc = a->cap ? a->cap * 2 : 256;
    char **v = realloc(a->names, nc * sizeof *v);
    if (!v) return a->rc = TP_ENOMEM;
    a->names = v;
    a->cap = nc;
  }
  if (!(a->names[a->n] = strdup(slash + 1))) return a->rc = TP_ENOMEM;
  a->n++;
  return 0;
}

/* Writes DATA/tmp/job-<id>.json for the job in s. */
static int write_spec(struct pool *p, struct slot *s, char *why, size_t whylen)
{
  const struct cfg *c = p->env.cfg;
  struct files_acc a;
  memset(&a, 0, sizeof a);
  struct jobspec js;
  memset(&js, 0, sizeof js);
  char dir[PATH_MAX];
  char *text = NULL;
  int rc = idx_series_files(p->env.idx, s->job.series_uid, add_file, &a);
  if (!rc && !a.n) rc = TP_ENOENT;
  if (rc) { tp_fail(why, whylen, rc, "the series' files: %s", tp_strerror(rc)); goto fail; }
  if ((rc = out_dirs(p, &s->job, s->out_dir, sizeof s->out_dir, s->out_rel, sizeof s->out_rel))) {
    tp_fail(why, whylen, rc, "unsafe series UID or profile");
    goto fail;
  }
  if (snprintf(dir, sizeof dir, "%s/%s", p->root, a.dir) >= (int)sizeof dir) { rc = TP_EPATH; goto fail; }
  js.job_id = s->job.id;
  snprintf(js.series_uid, sizeof js.series_uid, "%s", s->job.series_uid);
  js.series_dir = dir;
  js.files = a.names;
  js.nfiles = a.n;
  snprintf(js.profile, sizeof js.profile, "%s", s->job.profile);
  js.params = cJSON_Parse(s->job.params);
  if (!js.params) { rc = tp_fail(why, whylen, TP_EJOB, "stored params are not JSON"); goto fail; }
  js.output_dir = s->out_dir;
  js.stages = JOBSPEC_STAGE_MASK | JOBSPEC_STAGE_MESH;
  js.threads = cfg_job_threads(c);
  js.memory_mb = c->job_memory_mb;
  js.nice = c->job_nice;
  js.timeout_s = c->job_timeout_s;
  js.parent_pid = (long)getpid();  /* the worker stops if its parent is not this process */
  if (!(text = jobspec_write(&js))) { rc = TP_ENOMEM; goto fail; }
  if (snprintf(s->spec_path, sizeof s->spec_path, "%s/tmp/job-%lld.json", p->root, (long long)s->job.id) >=
      (int)sizeof s->spec_path) { rc = TP_EPATH; goto fail; }
  FILE *f = fopen(s->spec_path, "w");
  if (!f || fputs(text, f) < 0 || fclose(f) != 0) {
    if (f) fclose(f);
    rc = tp_fail(why, whylen, TP_EIO, "cannot write %s: %s", s->spec_path, strerror(errno));
    goto fail;
  }
fail:
  free(text);
  cJSON_Delete(js.params);
  for (size_t i = 0; i < a.n; i++) free(a.names[i]);
  free(a.names);
  return rc;
}

/* ---- ending a run ---- */

static void slot_release(struct slot *s);
static void close_handles(struct pool *p);

/* Retries the job (or fails it after the last attempt). */
static void end_retry(struct pool *p, struct slot *s, int status, const char *reason)
{
  const struct cfg *c = p->env.cfg;
  double now = now_s();
  int rc;
  metrics_job_seconds(s->job.profile, s->job.attempts < c->job_max_attempts ? "retried" : "failed", now - s->job.started_at);
  if (s->job.attempts < c->job_max_attempts) {
    double delay = (double)c->job_retry_s;
    for (int i = 1; i < s->job.attempts && delay < 86400; i++) delay *= 2;
    rc = jobq_retry(p->env.jobq, s->job.id, status, reason, now + delay, 0);
    log_warn("pool", "job will be retried job=%lld attempt=%d of=%d in_s=%.0f reason=\"%s\"", (long long)s->job.id,
             s->job.attempts, c->job_max_attempts, delay, reason);
  } else {
    char why[600];
    snprintf(why, sizeof why, "%s (after %d attempts)", reason, s->job.attempts);
    rc = jobq_finish(p->env.jobq, s->job.id, JOBQ_FAILED, status, why, now, NULL);
    log_error("pool", "job failed job=%lld series=%s profile=%s reason=\"%s\"", (long long)s->job.id,
              s->job.series_uid, s->job.profile, why);
  }
  if (rc) log_error("pool", "cannot record the end of job=%lld error=%s", (long long)s->job.id, tp_strerror(rc));
}

static void end_final(struct pool *p, struct slot *s, enum jobq_state st, int status, const char *reason)
{
  int rc = jobq_finish(p->env.jobq, s->job.id, st, status, reason, now_s(), NULL);
  metrics_job_seconds(s->job.profile, st == JOBQ_CANCELLED ? "cancelled" : "failed", now_s() - s->job.started_at);
  if (st == JOBQ_CANCELLED)
    log_info("pool", "job cancelled job=%lld series=%s profile=%s", (long long)s->job.id, s->job.series_uid, s->job.profile);
  else
    log_error("pool", "job failed job=%lld series=%s profile=%s reason=\"%s\"", (long long)s->job.id, s->job.series_uid,
              s->job.profile, reason);
  if (rc) log_error("pool", "cannot record the end of job=%lld error=%s", (long long)s->job.id, tp_strerror(rc));
}

/* Thread pool: checks the reported files and commits the result. */
static void commit_run(uv_work_t *w)
{
  struct slot *s = w->data;
  struct pool *p = s->p;
  struct jobq_result r;
  memset(&r, 0, sizeof r);
  snprintf(r.series_uid, sizeof r.series_uid, "%s", s->job.series_uid);
  snprintf(r.profile, sizeof r.profile, "%s", s->job.profile);
  r.job_id = s->job.id;
  r.degraded = s->result.degraded;
  s->commit_rc = 0;
  int have_mask = 0;
  for (int i = 0; i < s->result.nfiles && i < 4; i++) {
    const struct wevent_file *f = &s->result.files[i];
    char abs[PATH_MAX * 2];
    int64_t size = -1;
    char hash[STORE_HASH_HEX] = "";
    struct stat stt;
    if (!f->name[0] || strchr(f->name, '/') || f->name[0] == '.') {
      s->commit_rc = tp_fail(s->commit_why, sizeof s->commit_why, TP_EPATH, "result names an unsafe file \"%s\"", f->name);
      return;
    }
    snprintf(abs, sizeof abs, "%s/%s", s->out_dir, f->name);
    if (lstat(abs, &stt) != 0 || !S_ISREG(stt.st_mode) || store_hash_file(abs, &size, hash) != 0 ||
        size != f->size || strcmp(hash, f->hash) != 0) {
      s->commit_rc = tp_fail(s->commit_why, sizeof s->commit_why, TP_EIO,
                             "result file %s does not match what the worker reported (size %lld, reported %lld)",
                             f->name, (long long)size, (long long)f->size);
      return;
    }
    struct jobq_file *o = &r.files[r.nfiles++];
    snprintf(o->kind, sizeof o->kind, "%s", f->kind);
    snprintf(o->path, sizeof o->path, "%s/%.63s", s->out_rel, f->name);
    o->size = size;
    snprintf(o->hash, sizeof o->hash, "%.32s", hash);
    have_mask |= !strcmp(f->kind, "mask");
  }
  if (!have_mask) {
    s->commit_rc = tp_fail(s->commit_why, sizeof s->commit_why, TP_EINVAL, "result line without a mask");
    return;
  }
  s->commit_rc = jobq_finish(p->env.jobq, s->job.id, JOBQ_DONE, 0, s->result.degraded ? "degraded: see the report" : "",
                             now_s(), &r);
  if (s->commit_rc) snprintf(s->commit_why, sizeof s->commit_why, "cannot commit the result: %s", tp_strerror(s->commit_rc));
}

static void commit_done(uv_work_t *w, int status)
{
  struct slot *s = w->data;
  struct pool *p = s->p;
  (void)status;
  if (s->commit_rc == 0) {
    metrics_job_seconds(s->job.profile, "done", now_s() - s->job.started_at);
    /* the scheduler's service time is in its own seconds: a run takes speed times longer there */
    if (p->env.sched)
      sched_observe_service(p->env.sched, s->job.profile, (now_s() - s->job.started_at) * p->env.sched->clk.speed);
    log_info("pool", "job done job=%lld series=%s profile=%s attempt=%d seconds=%.1f degraded=%d", (long long)s->job.id,
             s->job.series_uid, s->job.profile, s->job.attempts, s->result.seconds, s->result.degraded);
  } else if (s->commit_rc == TP_EDB || s->commit_rc == TP_EDBBUSY || s->commit_rc == TP_EIO) {
    end_retry(p, s, 0, s->commit_why);
  } else {
    end_final(p, s, JOBQ_FAILED, 0, s->commit_why);
  }
  slot_release(s);
}

/* Both pipes closed and the process gone: decide how the run ended. */
static void slot_end(struct slot *s)
{
  struct pool *p = s->p;
  char reason[700];
  int status = s->term_signal ? 128 + s->term_signal : (int)s->exit_status;
  if (s->cancelled) {
    end_final(p, s, JOBQ_CANCELLED, status, "cancelled by request");
  } else if (s->stop_killed) {
    int rc = jobq_retry(p->env.jobq, s->job.id, status, "interrupted by a server stop", 0, 1);
    if (rc) log_error("pool", "cannot requeue job=%lld error=%s", (long long)s->job.id, tp_strerror(rc));
    else log_info("pool", "job requeued at stop job=%lld", (long long)s->job.id);
  } else if (s->protocol_error) {
    snprintf(reason, sizeof reason, "worker protocol error: %s", s->why);
    end_final(p, s, JOBQ_FAILED, status, reason);
  } else if (s->timed_out) {
    snprintf(reason, sizeof reason, "timed out after %d s (job_timeout_s)", p->env.cfg->job_timeout_s);
    end_retry(p, s, status, reason);
  } else if (s->term_signal) {
    snprintf(reason, sizeof reason, "worker killed by signal %d (%s)%s%s", s->term_signal, strsignal(s->term_signal),
             s->why[0] ? ": " : "", s->why);
    end_retry(p, s, status, reason);
  } else if (s->exit_status == 0 && s->have_result) {
    s->work.data = s;
    if (uv_queue_work(p->loop, &s->work, commit_run, commit_done) == 0) return;  /* slot released there */
    end_retry(p, s, 0, "cannot queue the result's check");
  } else if (s->exit_status == 0) {
    end_final(p, s, JOBQ_FAILED, 0, "worker protocol error: exited 0 without a result line");
  } else {
    int code = tp_err_from_exit((int)s->exit_status);
    const char *msg = s->have_error ? s->error.message : s->why;
    snprintf(reason, sizeof reason, "%s: %s", tp_errname(code), msg[0] ? msg : tp_strerror(code));
    if (tp_err_retryable(code)) end_retry(p, s, status, reason);
    else end_final(p, s, JOBQ_FAILED, status, reason);
  }
  slot_release(s);
}

static void slot_release(struct slot *s)
{
  struct pool *p = s->p;
  /* after a success the worker renamed every temporary; after anything else they are debris
   * (one job per output directory runs at a time: jobq_claim) */
  if (s->out_dir[0]) remove_temporaries(s->out_dir);
  if (s->spec_path[0]) unlink(s->spec_path);
  free(s->line);
  s->line = NULL;
  s->busy = 0;
  if (p->stopping && !pool_busy(p)) {
    uv_timer_stop(&p->grace);
    /* the last job: close the pool's own handles, then done */
    if (!uv_is_closing((uv_handle_t *)&p->tick)) close_handles(p);
  } else if (!p->stopping) {
    pool_kick(p);  /* a slot is free */
  }
}

static void on_slot_closed(uv_handle_t *h)
{
  struct slot *s = h->data;
  if (--s->handles == 0) slot_end(s);
}

static void kill_group(struct slot *s)
{
  if (!s->exited && s->proc.pid > 0) kill(-s->proc.pid, SIGKILL);
}

/* ---- the worker's output ---- */

static void protocol_error(struct slot *s, const char *fmt, const char *detail)
{
  if (s->protocol_error) return;
  s->protocol_error = 1;
  snprintf(s->why, sizeof s->why, fmt, detail);
  log_error("pool", "worker protocol error job=%lld error=\"%s\"", (long long)s->job.id, s->why);
  kill_group(s);
}

static void on_line(struct slot *s, const char *line, size_t n)
{
  struct pool *p = s->p;
  struct wevent ev;
  char err[256];
  if (s->protocol_error) return;
  if (wevent_parse(line, n, &ev, err, sizeof err) != 0) { protocol_error(s, "%s", err); return; }
  if (ev.job_id != s->job.id) { protocol_error(s, "%s", "an event line of another job"); return; }
  if (s->have_result || s->have_error) { protocol_error(s, "%s", "a line after the result"); return; }
  switch (ev.kind) {
  case WEV_START: break;
  case WEV_STAGE: case WEV_PROGRESS: case WEV_STAGE_DONE: {
    if (ev.stage[0]) snprintf(s->stage, sizeof s->stage, "%s", ev.stage);
    if (ev.kind == WEV_PROGRESS && ev.fraction >= 0 && ev.fraction <= 1) s->fraction = ev.fraction;
    double now = now_s();
    if (ev.kind == WEV_STAGE || now - s->progress_at >= PROGRESS_EVERY_S) {
      s->progress_at = now;
      jobq_progress(p->env.jobq, s->job.id, s->stage, s->fraction);
    }
    if (ev.kind == WEV_STAGE_DONE)
      log_info("pool", "stage done job=%lld stage=%s seconds=%.2f", (long long)s->job.id, ev.stage, ev.seconds);
    break;
  }
  case WEV_WARNING:
    log_warn("pool", "job degraded job=%lld stage=%s message=\"%s\"", (long long)s->job.id, ev.stage, ev.message);
    break;
  case WEV_RESULT: s->result = ev; s->have_result = 1; break;
  case WEV_ERROR: s->error = ev; s->have_error = 1; break;
  }
}

static void on_alloc(uv_handle_t *h, size_t hint, uv_buf_t *buf)
{
  (void)h;
  (void)hint;
  static __thread char chunk[65536];  /* loop thread only; consumed before the next read */
  buf->base = chunk;
  buf->len = sizeof chunk;
}

static void on_out(uv_stream_t *st, ssize_t n, const uv_buf_t *buf)
{
  struct slot *s = st->data;
  if (n < 0) {
    if (s->len && !s->protocol_error) protocol_error(s, "%s", "an unterminated last line");
    uv_close((uv_handle_t *)st, on_slot_closed);
    return;
  }
  for (ssize_t i = 0; i < n; i++) {
    char ch = buf->base[i];
    if (ch == '\n') {
      on_line(s, s->line ? s->line : "", s->len);
      s->len = 0;
      continue;
    }
    if (s->len >= WEVENT_LINE_MAX) { protocol_error(s, "%s", "a line longer than 64 KiB"); s->len = 0; continue; }
    if (s->len == s->cap) {
      size_t nc = s->cap ? s->cap * 2 : 1024;
      char *v = realloc(s->line, nc);
      if (!v) { protocol_error(s, "%s", "out of memory"); continue; }
      s->line = v;
      s->cap = nc;
    }
    s->line[s->len++] = ch;
  }
}

static void on_errout(uv_stream_t *st, ssize_t n, const uv_buf_t *buf)
{
  struct slot *s = st->data;
  if (n < 0) {
    if (s->elen) {
      s->eline[s->elen] = 0;
      log_info("worker", "job=%lld %s", (long long)s->job.id, s->eline);
    }
    uv_close((uv_handle_t *)st, on_slot_closed);
    return;
  }
  for (ssize_t i = 0; i < n; i++) {
    char ch = buf->base[i];
    if (ch == '\n' || s->elen == sizeof s->eline - 1) {
      s->eline[s->elen] = 0;
      if (s->elen) {
        log_info("worker", "job=%lld %s", (long long)s->job.id, s->eline);
        if (!s->protocol_error) snprintf(s->why, sizeof s->why, "%.500s", s->eline);
      }
      s->elen = 0;
      if (ch == '\n') continue;
    }
    s->eline[s->elen++] = ch;
  }
}

static void on_exit_cb(uv_process_t *proc, int64_t status, int sig)
{
  struct slot *s = proc->data;
  s->exited = 1;
  s->exit_status = status;
  s->term_signal = sig;
  uv_timer_stop(&s->timer);
  uv_close((uv_handle_t *)&s->timer, on_slot_closed);
  uv_close((uv_handle_t *)proc, on_slot_closed);
}

static void on_timeout(uv_timer_t *t)
{
  struct slot *s = t->data;
  s->timed_out = 1;
  log_warn("pool", "job timed out, killing job=%lld pid=%d timeout_s=%d", (long long)s->job.id, s->proc.pid,
           s->p->env.cfg->job_timeout_s);
  kill_group(s);
}

/* ---- starting a run ---- */

static int slot_start(struct pool *p, struct slot *s)
{
  char why[512] = "";
  int rc = write_spec(p, s, why, sizeof why);
  if (rc) {
    /* the series vanished or its files are not one directory: nothing a retry changes */
    memset(&s->result, 0, sizeof s->result);
    s->spec_path[0] = 0;
    end_final(p, s, JOBQ_FAILED, -1, why[0] ? why : tp_strerror(rc));
    s->out_dir[0] = 0;
    s->busy = 0;
    return rc;
  }
  mkdir(s->out_dir, 0755);  /* best effort; the worker creates it too */
  remove_temporaries(s->out_dir);
  uv_pipe_init(p->loop, &s->out, 0);
  uv_pipe_init(p->loop, &s->err, 0);
  uv_timer_init(p->loop, &s->timer);
  s->out.data = s->err.data = s->timer.data = s->proc.data = s;
  char *args[] = {p->worker, "run", s->spec_path, NULL};
  uv_stdio_container_t io[3];
  io[0].flags = UV_IGNORE;
  io[1].flags = (uv_stdio_flags)(UV_CREATE_PIPE | UV_WRITABLE_PIPE);
  io[1].data.stream = (uv_stream_t *)&s->out;
  io[2].flags = (uv_stdio_flags)(UV_CREATE_PIPE | UV_WRITABLE_PIPE);
  io[2].data.stream = (uv_stream_t *)&s->err;
  uv_process_options_t po;
  memset(&po, 0, sizeof po);
  po.file = p->worker;
  po.args = args;
  po.exit_cb = on_exit_cb;
  po.flags = UV_PROCESS_DETACHED;  /* its own process group: a kill reaches all of it */
  po.stdio_count = 3;
  po.stdio = io;
  int e = uv_spawn(p->loop, &s->proc, &po);
  if (e) {
    log_error("pool", "cannot start the worker job=%lld path=%s error=\"%s\"", (long long)s->job.id, p->worker, uv_strerror(e));
    /* proc was not started: close the pipes and timer; on_slot_closed ends the run */
    s->exited = 1;
    s->exit_status = tp_err_exit(TP_EIO);
    snprintf(s->why, sizeof s->why, "cannot start %.300s: %s", p->worker, uv_strerror(e));
    s->handles = 3;
    uv_close((uv_handle_t *)&s->out, on_slot_closed);
    uv_close((uv_handle_t *)&s->err, on_slot_closed);
    uv_close((uv_handle_t *)&s->timer, on_slot_closed);
    return TP_EIO;
  }
  s->handles = 4;
  jobq_set_pid(p->env.jobq, s->job.id, (long)s->proc.pid);
  uv_read_start((uv_stream_t *)&s->out, on_alloc, on_out);
  uv_read_start((uv_stream_t *)&s->err, on_alloc, on_errout);
  uv_timer_start(&s->timer, on_timeout, (uint64_t)p->env.cfg->job_timeout_s * 1000, 0);
  log_info("pool", "job started job=%lld series=%s profile=%s class=%s attempt=%d pid=%d", (long long)s->job.id,
           s->job.series_uid, s->job.profile, jobq_class_name(s->job.cls), s->job.attempts, s->proc.pid);
  return 0;
}

static void dispatch(struct pool *p)
{
  if (p->stopping) return;
  for (int i = 0; i < p->nslots; i++) {
    struct slot *s = &p->slots[i];
    if (s->busy) continue;
    struct jobq_job j;
    struct sched_state *ss = p->env.sched;
    if (ss) {
      ss->now = clk_now(&ss->clk);
      ss->slots = p->nslots;
      ss->busy_on_demand = ss->busy_prefetch = 0;
      for (int k = 0; k < p->nslots; k++)
        if (p->slots[k].busy) {
          if (p->slots[k].job.cls == JOBQ_ON_DEMAND) ss->busy_on_demand++;
          else ss->busy_prefetch++;
        }
    }
    int rc = jobq_claim(p->env.jobq, now_s(), sched_pick, ss, &j);
    if (rc == TP_ENOENT) return;
    if (rc) { log_error("pool", "claim failed error=%s", tp_strerror(rc)); return; }
    memset(s, 0, sizeof *s);
    s->p = p;
    s->busy = 1;
    s->job = j;
    s->exit_status = -1;
    slot_start(p, s);
  }
}

/* Cancels asked for by DELETE while the job runs. */
static void check_cancels(struct pool *p)
{
  for (int i = 0; i < p->nslots; i++) {
    struct slot *s = &p->slots[i];
    if (!s->busy || s->exited || s->cancelled) continue;
    struct jobq_job j;
    if (jobq_get(p->env.jobq, s->job.id, &j) == 0 && j.cancel_requested) {
      s->cancelled = 1;
      log_info("pool", "cancelling job=%lld pid=%d", (long long)s->job.id, s->proc.pid);
      kill_group(s);
    }
  }
}

static void on_tick(uv_timer_t *t)
{
  struct pool *p = t->data;
  check_cancels(p);
  dispatch(p);
}

/* A kick comes after an enqueue or a DELETE: both a cancel and a claim are looked at at once. */
static void on_kick(uv_async_t *a)
{
  struct pool *p = a->data;
  check_cancels(p);
  dispatch(p);
}

void pool_kick(struct pool *p)
{
  if (!p) return;
  pthread_mutex_lock(&p->kick_mu);
  if (p->kick_open) uv_async_send(&p->kick);
  pthread_mutex_unlock(&p->kick_mu);
}

/* ---- recovery and stop ---- */

/* A job left running by a server that died: kill its worker if it is still there. */
static int recover_one(void *arg, const struct jobq_job *j)
{
  struct pool *p = arg;
  if (j->pid > 0) {
    char path[64], cmd[4096], want[64];
    snprintf(path, sizeof path, "/proc/%ld/cmdline", j->pid);
    snprintf(want, sizeof want, "job-%lld.json", (long long)j->id);
    int fd = open(path, O_RDONLY | O_CLOEXEC);
    if (fd >= 0) {
      ssize_t n = read(fd, cmd, sizeof cmd - 1);
      close(fd);
      if (n > 0) {
        for (ssize_t i = 0; i < n; i++) if (!cmd[i]) cmd[i] = ' ';
        cmd[n] = 0;
        if (strstr(cmd, " run ") && strstr(cmd, want)) {
          log_warn("pool", "killing a worker left from the last run job=%lld pid=%ld", (long long)j->id, j->pid);
          kill(-(pid_t)j->pid, SIGKILL);
          kill((pid_t)j->pid, SIGKILL);
        }
      }
    }
  }
  char abs[PATH_MAX], rel[PATH_MAX];
  if (out_dirs(p, j, abs, sizeof abs, rel, sizeof rel) == 0) remove_temporaries(abs);
  log_info("pool", "job interrupted by the last stop, queued again job=%lld series=%s profile=%s attempts=%d",
           (long long)j->id, j->series_uid, j->profile, j->attempts);
  return 0;
}

static void on_pool_closed(uv_handle_t *h)
{
  struct pool *p = h->data;
  if (--p->handles == 0 && p->done) p->done(p->done_arg);
}

static void close_handles(struct pool *p)
{
  pthread_mutex_lock(&p->kick_mu);
  p->kick_open = 0;
  pthread_mutex_unlock(&p->kick_mu);
  uv_close((uv_handle_t *)&p->tick, on_pool_closed);
  uv_close((uv_handle_t *)&p->grace, on_pool_closed);
  uv_close((uv_handle_t *)&p->kick, on_pool_closed);
}

static void on_grace(uv_timer_t *t)
{
  struct pool *p = t->data;
  for (int i = 0; i < p->nslots; i++) {
    struct slot *s = &p->slots[i];
    if (!s->busy || s->exited) continue;
    s->stop_killed = 1;
    log_warn("pool", "stop: the grace period is over, killing job=%lld pid=%d", (long long)s->job.id, s->proc.pid);
    kill_group(s);
  }
}

void pool_stop(struct pool *p, int grace_s, void (*done)(void *), void *arg)
{
  p->stopping = 1;
  p->done = done;
  p->done_arg = arg;
  uv_timer_stop(&p->tick);
  int busy = pool_busy(p);
  if (!busy) {
    close_handles(p);
    return;
  }
  check_cancels(p);  /* a cancelled job does not get the grace period */
  log_info("pool", "stop: waiting for running jobs jobs=%d grace_s=%d", busy, grace_s);
  uv_timer_start(&p->grace, on_grace, (uint64_t)grace_s * 1000, 0);
}

void pool_free(struct pool *p)
{
  if (!p) return;
  pthread_mutex_destroy(&p->kick_mu);
  free(p->slots);
  free(p);
}

int pool_start(uv_loop_t *loop, const struct pool_env *env, struct pool **out, char *err, size_t errlen)
{
  *out = NULL;
  struct pool *p = calloc(1, sizeof *p);
  int rc;
  if (!p) return TP_ENOMEM;
  p->loop = loop;
  p->env = *env;
  pthread_mutex_init(&p->kick_mu, NULL);
  p->nslots = cfg_workers(env->cfg);
  p->slots = calloc((size_t)p->nslots, sizeof *p->slots);
  if (!p->slots) { rc = TP_ENOMEM; goto fail; }
  if ((rc = pool_worker_path(env->cfg, p->worker, sizeof p->worker))) {
    snprintf(err, errlen, "cannot find tetrapacs-worker: %s", tp_strerror(rc));
    goto fail;
  }
  if (access(p->worker, X_OK) != 0) {
    snprintf(err, errlen, "worker %s is not executable: %s (set worker_path)", p->worker, strerror(errno));
    rc = TP_ECONFIG;
    goto fail;
  }
  if (!realpath(store_root(env->store), p->root)) {
    snprintf(err, errlen, "data directory %s: %s", store_root(env->store), strerror(errno));
    rc = TP_EIO;
    goto fail;
  }
  char results[PATH_MAX + 16];
  snprintf(results, sizeof results, "%s/results", p->root);
  if (mkdir(results, 0755) != 0 && errno != EEXIST) {
    snprintf(err, errlen, "cannot create %s: %s", results, strerror(errno));
    rc = TP_EIO;
    goto fail;
  }
  if ((rc = jobq_recover(env->jobq, now_s(), recover_one, p))) {
    snprintf(err, errlen, "job queue recovery failed: %s", tp_strerror(rc));
    goto fail;
  }
  uv_timer_init(loop, &p->tick);
  uv_timer_init(loop, &p->grace);
  uv_async_init(loop, &p->kick, on_kick);
  p->kick_open = 1;
  p->tick.data = p->grace.data = p->kick.data = p;
  p->handles = 3;
  uv_timer_start(&p->tick, on_tick, 0, TICK_MS);
  log_info("pool", "started workers=%d threads_per_job=%d worker=%s timeout_s=%d memory_mb=%ld max_attempts=%d", p->nslots,
           cfg_job_threads(env->cfg), p->worker, env->cfg->job_timeout_s, env->cfg->job_memory_mb,
           env->cfg->job_max_attempts);
  *out = p;
  return 0;
fail:
  pool_free(p);
  return rc;
}
