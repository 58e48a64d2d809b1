/* srv: start-up, the main libuv loop and shutdown (see srv.h).
 *
 * The loop also runs the worker pool (pool.h); the stable sweep's thread-pool work queues the
 * jobs a newly stable series triggers (auto_profiles, stale results) and the loop then kicks the
 * pool. Shutdown stops the pool first: running jobs get shutdown_grace_s, the rest are queued
 * again for the next start.
 *
 * The loop thread never blocks: the stable sweep is an index write, so the timer hands it to
 * libuv's thread pool (uv_queue_work), which queues it to the index's committer; the result
 * is logged back on the loop in the after-work callback. Shutdown order: stop the loop's
 * handles, stop the DICOM listener (associations in flight finish within shutdown_grace_s),
 * stop HTTP, then close the index (pending commits finish, WAL checkpointed). */
#include "srv.h"

#include "api_schedule.h"
#include "clock.h"
#include "http.h"
#include "idx_sqlite.h"
#include "ingest.h"
#include "jobq.h"
#include "log.h"
#include "pool.h"
#include "peak.h"
#include "recover.h"
#include "sched.h"
#include "scp.h"
#include "store.h"
#include "tp_err.h"
#include "version.h"

#include <assert.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/time.h>
#include <time.h>
#include <uv.h>

struct srv {
  const struct cfg *cfg;
  struct idx *ix;
  struct jobq *jq;
  struct pool *pool;
  int queued;           /* jobs the last sweep queued (the loop kicks the pool) */
  uv_loop_t loop;
  uv_signal_t sigterm, sigint;
  uv_timer_t sweep_timer;
  uv_work_t sweep_work;
  int sweep_busy;       /* a sweep is queued or running */
  int stopping;
  struct idx_stable *stable;  /* result of the last sweep (loop thread after completion) */
  size_t n_stable;
  int sweep_rc;
  double next_prune;    /* when the sweep next prunes the access log (0: at the first sweep) */
  /* the prefetch scheduler: the pool's state, the call-peak model and its periodic update on
   * the thread pool (the model is touched only by that work, one at a time) */
  struct sched_state sched;   /* loop thread */
  struct peak_cfg pc;
  struct peak_model *model;
  uv_timer_t sched_timer;
  uv_work_t sched_work;
  int sched_busy, sched_rc;
  int64_t last_call_id;       /* access-log rows read so far */
  double calls_since;         /* real time: older rows (8 weeks before the start) are not read */
  struct peak_call *calls;
  size_t ncalls, callcap;
  struct sched_state w;       /* the work's copy: its od_share and the forecast it writes */
  struct peak_day day;        /* today on the scheduler's clock (written by the work) */
  struct api_schedule_view view;
};

static double now_s(void)
{
  struct timeval tv;
  gettimeofday(&tv, NULL);
  return (double)tv.tv_sec + tv.tv_usec / 1e6;
}

/* The triggers of a series that became stable: its results computed from fewer instances are
 * marked stale and queued again (with the params they were made with), and every profile
 * configured for its modality that has no fresh result is queued (class auto). Enqueue joins an
 * active job, so a sweep repeated after a restart queues nothing twice, and a result that is
 * done and fresh is never recomputed. Returns the number of jobs created. */
struct trig { struct srv *s; const struct idx_stable *st; int created; };

static int requeue_stale(void *arg, const struct jobq_result *r)
{
  struct trig *t = arg;
  if (!r->stale) return 0;
  struct jobq_job j;
  int created = 0;
  int rc = jobq_enqueue(t->s->jq, r->series_uid, r->profile, r->params, JOBQ_AUTO, now_s(), &j, &created);
  if (rc) log_error("main", "cannot queue the stale result again series=%s profile=%s error=%s", r->series_uid, r->profile,
                    tp_strerror(rc));
  else if (created) {
    t->created++;
    log_info("main", "result stale, queued again series=%s profile=%s job=%lld", r->series_uid, r->profile, (long long)j.id);
  }
  return 0;
}

static int trigger(struct srv *s, const struct idx_stable *st)
{
  struct trig t = {s, st, 0};
  int rc = jobq_mark_stale(s->jq, st->series_uid, st->last_instance_at);
  if (!rc) rc = jobq_results_of(s->jq, st->series_uid, requeue_stale, &t);
  if (rc) log_error("main", "stale check failed series=%s error=%s", st->series_uid, tp_strerror(rc));
  for (size_t i = 0; i < s->cfg->n_auto; i++) {
    const struct cfg_auto *a = &s->cfg->auto_profiles[i];
    if (strcmp(a->modality, st->modality) != 0) continue;
    struct jobq_result r;
    if (jobq_result_get(s->jq, st->series_uid, a->profile, &r) == 0 && !r.stale) continue;
    struct jobq_job j;
    int created = 0;
    rc = jobq_enqueue(s->jq, st->series_uid, a->profile, "{}", JOBQ_AUTO, now_s(), &j, &created);
    if (rc) log_error("main", "cannot queue job series=%s profile=%s error=%s", st->series_uid, a->profile, tp_strerror(rc));
    else if (created) {
      t.created++;
      log_info("main", "job queued series=%s profile=%s class=auto job=%lld", st->series_uid, a->profile, (long long)j.id);
    }
  }
  return t.created;
}

/* Access-log rows older than access_log_days go at the first sweep and then daily (0: kept),
 * in batches of 5,000 rows, each its own short transaction (thread pool). */
static void prune_access_log(struct srv *s)
{
  double now = now_s();
  if (s->cfg->access_log_days <= 0 || now < s->next_prune) return;
  s->next_prune = now + 86400.0;
  long n = 0;
  int rc = jobq_prune_access(s->jq, now - 86400.0 * s->cfg->access_log_days, 5000, &n);
  if (rc) log_error("main", "access log pruning failed error=%s", tp_strerror(rc));
  else if (n) log_info("main", "access log pruned rows=%ld access_log_days=%d", n, s->cfg->access_log_days);
}

static void sweep_run(uv_work_t *w)  /* thread pool */
{
  struct srv *s = w->data;
  s->queued = 0;
  prune_access_log(s);
  s->sweep_rc = idx_sweep(s->ix, now_s(), (double)s->cfg->stable_age_s, &s->stable, &s->n_stable);
  for (size_t i = 0; !s->sweep_rc && i < s->n_stable; i++) s->queued += trigger(s, &s->stable[i]);
}

static void sweep_done(uv_work_t *w, int status)  /* loop thread */
{
  struct srv *s = w->data;
  (void)status;
  if (s->sweep_rc) log_error("main", "stable sweep failed error=%s", tp_strerror(s->sweep_rc));
  for (size_t i = 0; i < s->n_stable; i++)
    log_info("main", "series stable series=%s instances=%lld stable_age_s=%d", s->stable[i].series_uid,
             (long long)s->stable[i].instances, s->cfg->stable_age_s);
  free(s->stable);
  s->stable = NULL;
  s->n_stable = 0;
  s->sweep_busy = 0;
  /* the arriving prefetch load (sched.h): each auto job the sweep queued, at its mean run time */
  double now = clk_now(&s->sched.clk);
  for (int i = 0; i < s->queued; i++) sched_observe_prefetch(&s->sched, now, sched_service(&s->sched, NULL));
  if (s->queued && s->pool && !s->stopping) pool_kick(s->pool);
}

static void kick(void *arg) { pool_kick(arg); }

static void on_pool_stopped(void *arg)
{
  (void)arg;
  log_info("main", "worker pool stopped");
}

static void on_sweep_timer(uv_timer_t *t)
{
  struct srv *s = t->data;
  if (s->sweep_busy || s->stopping) return;
  s->sweep_busy = 1;
  s->sweep_work.data = s;
  if (uv_queue_work(&s->loop, &s->sweep_work, sweep_run, sweep_done) != 0) s->sweep_busy = 0;
}

/* ---- the scheduler's model update (every 15 scheduler minutes) ---- */

static int add_call(void *arg, const struct jobq_call *c)   /* thread pool */
{
  struct srv *s = arg;
  if (s->ncalls == s->callcap) {
    size_t n = s->callcap ? s->callcap * 2 : 4096;
    struct peak_call *v = realloc(s->calls, n * sizeof *v);
    if (!v) return TP_ENOMEM;
    s->calls = v;
    s->callcap = n;
  }
  /* the log keeps real time; the model counts on the scheduler's clock */
  s->calls[s->ncalls].at = clk_map(&s->w.clk, c->at);
  s->calls[s->ncalls].key = peak_call_key(c->series_uid, c->requester);
  s->ncalls++;
  s->last_call_id = c->id;
  sched_observe_call(&s->w, c->status == 202);
  return 0;
}

static void sched_run(uv_work_t *w)   /* thread pool */
{
  struct srv *s = w->data;
  int rc = 0;
  s->ncalls = 0;
  for (;;) {   /* in batches, so that a long log is not one huge read */
    size_t n0 = s->ncalls;
    if ((rc = jobq_calls_since(s->jq, s->last_call_id, s->calls_since, 50000, add_call, s))) break;
    if (s->ncalls - n0 < 50000) break;
  }
  double now = clk_now(&s->w.clk);
  struct peak_day d;
  if (!rc) rc = peak_observe(s->model, s->calls, s->ncalls, now);
  if (!rc) rc = peak_forecast(s->model, now, SCHED_STEPS, &s->w.step0, NULL, s->w.upper, s->w.peak);
  if (!rc) rc = peak_day_of(&s->pc, now, &d);
  s->sched_rc = rc;
  if (rc) return;
  s->day = d;
  /* the view: today's day type, its 96 bins, the calls counted today */
  struct api_schedule_view *v = &s->view;
  v->clock_now = now;
  v->ymd = d.ymd;
  v->day_type = d.type;
  long k = (long)((now - d.start) / PEAK_BIN_S);
  v->bin_now = d.bin[k < 0 ? 0 : k >= d.nsteps ? d.nsteps - 1 : k];
  for (int b = 0; b < PEAK_BINS; b++) {
    v->mean[b] = peak_mean(s->model, d.type, b);
    v->upper[b] = peak_upper(s->model, d.type, b);
    v->peak[b] = (unsigned char)peak_is_peak(s->model, d.type, b);
  }
  struct peak_day cd;
  if (!peak_today(s->model, v->today, &cd) || cd.ymd != d.ymd) memset(v->today, 0, sizeof v->today);
  peak_stats(s->model, &v->calls_seen, &v->calls_counted, NULL);
}

static void sched_done(uv_work_t *w, int status)   /* loop thread */
{
  struct srv *s = w->data;
  (void)status;
  s->sched_busy = 0;
  if (s->sched_rc) {
    log_error("main", "scheduler model update failed error=%s", tp_strerror(s->sched_rc));
    return;
  }
  s->sched.step0 = s->w.step0;
  s->sched.step_s = PEAK_BIN_S;
  s->sched.nsteps = SCHED_STEPS;
  memcpy(s->sched.upper, s->w.upper, sizeof s->sched.upper);
  memcpy(s->sched.peak, s->w.peak, sizeof s->sched.peak);
  s->sched.od_share = s->w.od_share;
  struct api_schedule_view *v = &s->view;
  snprintf(v->policy, sizeof v->policy, "%s", sched_policy_name(s->sched.policy));
  snprintf(v->timezone, sizeof v->timezone, "%s", s->cfg->timezone);
  v->clock_speed = s->sched.clk.speed;
  v->virtual_clock = s->cfg->clock_start[0] != 0;
  v->slots = cfg_workers(s->cfg);
  v->reserve = sched_reserve(&s->sched, v->clock_now);
  /* the reservation over the rest of today, per wall-clock bin (a bin twice on a 25-hour day:
   * the larger); bins already past: -1 */
  for (int b = 0; b < PEAK_BINS; b++) v->reserve_bin[b] = -1;
  for (int k = 0; k < s->day.nsteps; k++) {
    double t0 = s->day.start + k * (double)PEAK_BIN_S;
    if (t0 + PEAK_BIN_S <= v->clock_now) continue;
    int r = sched_reserve(&s->sched, t0 > v->clock_now ? t0 : v->clock_now);
    int b = s->day.bin[k];
    if (r > v->reserve_bin[b]) v->reserve_bin[b] = r;
  }
  v->next_peak = sched_next_peak(&s->sched, v->clock_now);
  v->od_share = s->sched.od_share;
  v->nprof = s->sched.nprof;
  memcpy(v->prof, s->sched.prof, sizeof v->prof);
  v->sched = s->sched;   /* the jobs' deadlines (api_schedule_deadline) */
  api_schedule_publish(v);
  if (s->pool && !s->stopping) pool_kick(s->pool);   /* the reservation may have changed */
}

static void on_sched_timer(uv_timer_t *t)
{
  struct srv *s = t->data;
  if (s->sched_busy || s->stopping) return;
  s->sched_busy = 1;
  s->w.clk = s->sched.clk;
  s->w.od_share = s->sched.od_share;
  s->sched_work.data = s;
  if (uv_queue_work(&s->loop, &s->sched_work, sched_run, sched_done) != 0) s->sched_busy = 0;
}

/* Measured service times of the jobs done before this start (the newest 200). */
static int add_service(void *arg, const struct jobq_job *j)
{
  struct srv *s = arg;
  if (j->finished_at > j->started_at && j->started_at > 0)
    sched_observe_service(&s->sched, j->profile, (j->finished_at - j->started_at) * s->sched.clk.speed);
  return 0;
}

static void on_signal(uv_signal_t *h, int signum)
{
  struct srv *s = h->data;
  if (s->stopping) return;
  s->stopping = 1;
  log_info("main", "signal received, stopping signal=%s", signum == SIGTERM ? "SIGTERM" : "SIGINT");
  uv_timer_stop(&s->sweep_timer);
  uv_close((uv_handle_t *)&s->sweep_timer, NULL);
  uv_close((uv_handle_t *)&s->sched_timer, NULL);
  uv_close((uv_handle_t *)&s->sigterm, NULL);
  uv_close((uv_handle_t *)&s->sigint, NULL);
  /* running jobs get shutdown_grace_s, the rest go back to the queue */
  if (s->pool) pool_stop(s->pool, s->cfg->shutdown_grace_s, on_pool_stopped, s);
  /* uv_run returns once the handles are closed, the pool's too, and a sweep in flight has
   * completed */
}

int srv_run(const struct cfg *cfg)
{
  char err[1024] = "";
  char path[STORE_PATH_MAX];
  struct store *st = NULL;
  struct ingest *g = NULL;
  struct http *h = NULL;
  struct scp *scp = NULL;
  struct srv s;
  int rc, loop_ok = 0;
  memset(&s, 0, sizeof s);
  s.cfg = cfg;
  double started = now_s();
  log_set_level(cfg->log_level);
  /* the call-peak model's zone, set before any thread starts (peak.h: no setenv later) */
  if (cfg->timezone[0]) {
    setenv("TZ", cfg->timezone, 1);
    tzset();
  }
  signal(SIGPIPE, SIG_IGN);  /* a peer that vanishes must not kill the server */
  log_info("main", "starting version=%s data_dir=%s dicom_port=%d http_port=%d aet=%s", TP_VERSION,
           cfg->data_dir, cfg->dicom_port, cfg->http_port, cfg->aet);

  if ((rc = store_open(cfg->data_dir, &st, err, sizeof err))) {
    log_error("main", "cannot open data directory dir=%s error=\"%s\"", cfg->data_dir, err[0] ? err : tp_strerror(rc));
    goto fail;
  }
  if (snprintf(path, sizeof path, "%s/index.sqlite", cfg->data_dir) >= (int)sizeof path) { rc = TP_EPATH; goto fail; }
  if ((rc = idx_sqlite_open(path, &s.ix, err, sizeof err))) {
    log_error("main", "cannot open index path=%s error=\"%s\"", path, err);
    goto fail;
  }
  if (!store_was_clean(st)) {
    /* the crash window: rows and files of the last 10 minutes before the newest row */
    struct recover_stats rs;
    if ((rc = recover_run(st, s.ix, 600.0, &rs))) {
      log_error("main", "recovery after unclean stop failed error=%s", tp_strerror(rc));
      goto fail;
    }
    /* a new data directory has no marker either: say nothing when there was nothing to check */
    if (rs.rows_checked || rs.files_checked)
      log_info("main", "recovery after unclean stop rows_checked=%ld rows_fixed=%ld rows_removed=%ld "
               "rows_torn=%ld rows_upgraded=%ld rows_mismatch=%ld rows_missing_file=%ld files_checked=%ld "
               "orphans_removed=%ld", rs.rows_checked, rs.rows_fixed, rs.rows_removed, rs.rows_torn,
               rs.rows_upgraded, rs.rows_mismatch, rs.rows_missing_file, rs.files_checked, rs.orphans_removed);
  }
  if ((rc = jobq_sqlite_open(path, &s.jq, err, sizeof err))) {
    log_error("main", "cannot open the job queue path=%s error=\"%s\"", path, err);
    goto fail;
  }
  struct ingest_opts io = {cfg->min_free_mb, cfg->duplicates == CFG_DUP_REPLACE};
  if ((rc = ingest_new(s.ix, st, &io, &g))) goto fail;

  if (uv_loop_init(&s.loop) != 0) { rc = TP_EINTERNAL; goto fail; }
  loop_ok = 1;
  uv_signal_init(&s.loop, &s.sigterm);
  uv_signal_init(&s.loop, &s.sigint);
  s.sigterm.data = s.sigint.data = &s;
  uv_signal_start(&s.sigterm, on_signal, SIGTERM);
  uv_signal_start(&s.sigint, on_signal, SIGINT);
  {
    /* the scheduler: policy, clock, model (the prior until the access log teaches it) */
    sched_state_init(&s.sched, cfg_workers(cfg));
    s.sched.policy = (enum sched_policy)cfg->sched_policy;
    s.sched.beta = cfg->reserve_beta;
    s.sched.hit_target = cfg->hit_target;
    double vstart = 0;
    clk_parse_start(cfg->clock_start, &vstart);   /* checked by cfg */
    clk_init(&s.sched.clk, started, vstart, cfg->clock_speed);
    peak_cfg_defaults(&s.pc);
    snprintf(s.pc.tz, sizeof s.pc.tz, "%s", cfg->timezone);
    s.pc.nholidays = cfg->n_holidays;
    memcpy(s.pc.holidays, cfg->holidays, sizeof s.pc.holidays);
    s.pc.prior_weight = cfg->model_prior_weight;
    s.pc.half_life_days = cfg->model_half_life_days;
    s.pc.daily_calls = cfg->model_daily_calls;
    if ((rc = peak_new(&s.pc, NULL, &s.model))) {
      log_error("main", "cannot set up the call-peak model error=%s", tp_strerror(rc));
      uv_close((uv_handle_t *)&s.sigterm, NULL);
      uv_close((uv_handle_t *)&s.sigint, NULL);
      uv_run(&s.loop, UV_RUN_DEFAULT);
      goto fail;
    }
    s.calls_since = started - 56 * 86400.0;
    jobq_list(s.jq, JOBQ_DONE, NULL, 200, add_service, &s);
    log_info("main", "scheduler policy=%s timezone=%s clock_speed=%g clock_start=%s", sched_policy_name(s.sched.policy),
             cfg->timezone[0] ? cfg->timezone : "system", cfg->clock_speed, cfg->clock_start[0] ? cfg->clock_start : "real");
    struct pool_env pe = {cfg, s.jq, s.ix, st, &s.sched};
    if ((rc = pool_start(&s.loop, &pe, &s.pool, err, sizeof err))) {
      log_error("main", "cannot start the worker pool error=\"%s\"", err);
      uv_close((uv_handle_t *)&s.sigterm, NULL);
      uv_close((uv_handle_t *)&s.sigint, NULL);
      uv_run(&s.loop, UV_RUN_DEFAULT);
      goto fail;
    }
  }
  uv_timer_init(&s.loop, &s.sweep_timer);
  s.sweep_timer.data = &s;
  {
    /* the sweep granularity: a quarter of stable_age_s, between 1 and 10 s; the first sweep
     * runs at once, so series that aged while the server was down become stable now */
    uint64_t every = (uint64_t)cfg->stable_age_s * 250;
    if (every < 1000) every = 1000;
    if (every > 10000) every = 10000;
    uv_timer_start(&s.sweep_timer, on_sweep_timer, 0, every);
  }
  uv_timer_init(&s.loop, &s.sched_timer);
  s.sched_timer.data = &s;
  {
    /* the model update: every 15 scheduler minutes (900 / clock_speed real s, 1 s to 5 min) */
    double every = 900.0 / cfg->clock_speed;
    if (every < 1) every = 1;
    if (every > 300) every = 300;
    uv_timer_start(&s.sched_timer, on_sched_timer, 0, (uint64_t)(every * 1000));
  }

  /* DICOM first, HTTP last: once /api/v1/health answers, the DICOM port accepts too */
  struct http_ctx hctx = {cfg, s.ix, st, s.jq, kick, s.pool, started};
  if ((rc = scp_start(cfg, g, &scp, err, sizeof err)) ||
      (rc = http_start(&hctx, &h, err, sizeof err))) {
    log_error("main", "cannot start the %s listener error=\"%s\"", scp ? "HTTP" : "DICOM", err);
    s.stopping = 1;
    uv_close((uv_handle_t *)&s.sweep_timer, NULL);
    uv_close((uv_handle_t *)&s.sched_timer, NULL);
    uv_close((uv_handle_t *)&s.sigterm, NULL);
    uv_close((uv_handle_t *)&s.sigint, NULL);
    pool_stop(s.pool, 0, on_pool_stopped, &s);
    uv_run(&s.loop, UV_RUN_DEFAULT);
    goto fail;
  }
  log_info("http", "listening bind=%s port=%d", cfg->http_bind, cfg->http_port);
  log_info("main", "ready");
  uv_run(&s.loop, UV_RUN_DEFAULT);

  if (scp_stop(scp, cfg->shutdown_grace_s) != 0) {
    /* association threads still hold the ingest and the index: leave them to the exit;
     * everything they acknowledged is already durable */
    http_stop(h);
    log_error("main", "stopped with association threads still running");
    return 1;
  }
  scp = NULL;
  http_stop(h);
  h = NULL;
  pool_free(s.pool);
  s.pool = NULL;
  peak_free(s.model);
  s.model = NULL;
  free(s.calls);
  s.calls = NULL;
  ingest_free(g);
  g = NULL;
  jobq_close(s.jq);
  s.jq = NULL;
  /* an index that stopped taking writes (a failed flush) may hold rows and files of instances
   * that were refused: no clean-stop marker, so that the next start reconciles them */
  char why[512];
  int ix_failed = idx_status(s.ix, why, sizeof why);
  idx_close(s.ix);
  s.ix = NULL;
  if (ix_failed) log_error("main", "index failed while running (%s): the next start runs recovery", why);
  else if (store_mark_clean(st) != 0) log_warn("main", "cannot write the clean-stop marker");
  store_free(st);
  uv_loop_close(&s.loop);
  log_info("main", ix_failed ? "stopped" : "stopped cleanly");
  return 0;
fail:
  peak_free(s.model);
  free(s.calls);
  scp_stop(scp, 0);
  http_stop(h);
  pool_free(s.pool);
  ingest_free(g);
  jobq_close(s.jq);
  idx_close(s.ix);
  store_free(st);
  if (loop_ok) uv_loop_close(&s.loop);
  return 1;
}
