/* Unit tests for the job queue (server/jobq_sqlite.c) and the plain scheduling decision
 * (server/sched.c), on a real index database: enqueue joins an active job with the same series,
 * profile and params (and an on-demand request raises an auto job); claims take on-demand jobs
 * first, then the oldest, never a series still receiving, never a second job of one (series,
 * profile), never before next_try_at; retry, finish with a result, cancel of a queued and of a
 * running job; start-up recovery requeues running jobs with their attempt counted; a result
 * turns stale when a later instance arrives; access-log rows are written; the state survives a
 * reopen. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "idx_sqlite.h"
#include "jobq.h"
#include "sched.h"
#include "tp_err.h"
#include "tp_test.h"

static char dir[64];
static char dbpath[128];
static char err[512];
static struct idx *ix;
static struct jobq *q;

/* one instance of series `series` received at t (the series becomes 'receiving') */
static void put(const char *series, const char *sop, double t)
{
  struct idx_instance in;
  memset(&in, 0, sizeof in);
  in.study_uid = "1.2.3";
  in.series_uid = series;
  in.modality = "CT";
  in.sop_uid = sop;
  in.sop_class_uid = "1.2.840.10008.5.1.4.1.1.2";
  in.transfer_syntax_uid = "1.2.840.10008.1.2.1";
  in.path = "dicom/x";
  in.size = 1;
  in.hash = "00";
  in.received_at = t;
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), 0);
}

static void sweep(double now)
{
  struct idx_stable *v = NULL;
  size_t n = 0;
  assert_int_equal(idx_sweep(ix, now, 10, &v, &n), 0);
  free(v);
}

static int setup(void **state)
{
  (void)state;
  if (tp_test_mkdtemp(dir, sizeof dir, "jobq-test")) return -1;
  snprintf(dbpath, sizeof dbpath, "%s/index.sqlite", dir);
  if (idx_sqlite_open(dbpath, &ix, err, sizeof err)) return -1;
  if (jobq_sqlite_open(dbpath, &q, err, sizeof err)) return -1;
  return 0;
}

static int teardown(void **state)
{
  (void)state;
  jobq_close(q);
  idx_close(ix);
  return tp_test_rmtree(dir);
}

static void enqueue_joins(void **state)
{
  (void)state;
  struct jobq_job a, b, c;
  int created = 0;
  assert_int_equal(jobq_enqueue(q, "1.2.3.4", "ct-bone", "{}", JOBQ_AUTO, 100, &a, &created), 0);
  assert_int_equal(created, 1);
  assert_int_equal(a.state, JOBQ_QUEUED);
  assert_int_equal(a.cls, JOBQ_AUTO);
  assert_int_equal(jobq_enqueue(q, "1.2.3.4", "ct-bone", "{}", JOBQ_ON_DEMAND, 101, &b, &created), 0);
  assert_int_equal(created, 0);
  assert_int_equal(b.id, a.id);
  assert_int_equal(b.cls, JOBQ_ON_DEMAND);  /* raised: a client waits for it now */
  /* other params: another job */
  assert_int_equal(jobq_enqueue(q, "1.2.3.4", "ct-bone", "{\"mesh\":{\"edge_mm\":3}}", JOBQ_AUTO, 102, &c, &created), 0);
  assert_int_equal(created, 1);
  assert_true(c.id != a.id);
  /* a finished job is not joined */
  struct jobq_job d;
  assert_int_equal(jobq_cancel(q, a.id, 103, &d), 0);
  assert_int_equal(d.state, JOBQ_CANCELLED);
  assert_int_equal(jobq_enqueue(q, "1.2.3.4", "ct-bone", "{}", JOBQ_AUTO, 104, &d, &created), 0);
  assert_int_equal(created, 1);
  assert_true(d.id != a.id);
}

/* A new job takes its series' urgency and requested time (schema 6) as the index holds them when
 * it is queued: a later instance with the tags sets them, one without leaves them; the claim hands
 * them to the pick; a series without them gives a job without them. */
static struct jobq_job seen;
static int pick_first(void *arg, const struct jobq_job *v, size_t n)
{
  (void)arg;
  if (n) seen = v[0];
  return n ? 0 : -1;
}

static void job_takes_series_urgency(void **state)
{
  (void)state;
  struct idx_instance in;
  memset(&in, 0, sizeof in);
  in.study_uid = "1.2.3";
  in.series_uid = "1.8.1";
  in.modality = "CT";
  in.sop_uid = "1.8.1.1";
  in.sop_class_uid = "1.2.840.10008.5.1.4.1.1.2";
  in.transfer_syntax_uid = "1.2.840.10008.1.2.1";
  in.path = "dicom/x";
  in.size = 1;
  in.hash = "00";
  in.received_at = 10;
  in.urgency = "HIGH";
  in.wanted_at = 1796797800;
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), 0);
  in.sop_uid = "1.8.1.2";   /* an instance without the tags leaves the series' */
  in.urgency = "";
  in.wanted_at = 0;
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), 0);
  in.sop_uid = "1.8.1.3";   /* one with another priority sets it */
  in.urgency = "STAT";
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), 0);
  put("1.8.2", "1.8.2.1", 10);   /* no tags */
  sweep(100);
  struct jobq_job a, b, c;
  int created;
  assert_int_equal(jobq_enqueue(q, "1.8.1", "ct-bone", "{}", JOBQ_AUTO, 1, &a, &created), 0);
  assert_int_equal(a.urgency, JOBQ_URG_STAT);
  assert_true(a.wanted_at == 1796797800);
  assert_int_equal(jobq_enqueue(q, "1.8.2", "ct-bone", "{}", JOBQ_AUTO, 2, &b, &created), 0);
  assert_int_equal(b.urgency, JOBQ_URG_NONE);
  assert_true(b.wanted_at == 0);
  assert_int_equal(jobq_enqueue(q, "1.8.9", "ct-bone", "{}", JOBQ_ON_DEMAND, 3, &c, &created), 0);   /* no series row */
  assert_int_equal(c.urgency, JOBQ_URG_NONE);
  assert_int_equal(jobq_get(q, a.id, &c), 0);
  assert_int_equal(c.urgency, JOBQ_URG_STAT);
  assert_true(c.wanted_at == 1796797800);
  struct jobq_job j;
  memset(&seen, 0, sizeof seen);
  assert_int_equal(jobq_claim(q, 200, pick_first, NULL, &j), 0);
  assert_int_equal(seen.id, a.id);
  assert_int_equal(seen.urgency, JOBQ_URG_STAT);
  assert_true(seen.wanted_at == 1796797800);
}

static void claim_order(void **state)
{
  (void)state;
  put("1.9.1", "1.9.1.1", 10);
  put("1.9.2", "1.9.2.1", 10);
  put("1.9.3", "1.9.3.1", 1000);  /* still receiving at the sweep */
  sweep(100);
  struct jobq_job j, a1, a2, od, rx;
  int created;
  assert_int_equal(jobq_enqueue(q, "1.9.1", "ct-bone", "{}", JOBQ_AUTO, 1, &a1, &created), 0);
  assert_int_equal(jobq_enqueue(q, "1.9.3", "ct-bone", "{}", JOBQ_ON_DEMAND, 1, &rx, &created), 0);
  assert_int_equal(jobq_enqueue(q, "1.9.2", "ct-bone", "{}", JOBQ_AUTO, 2, &a2, &created), 0);
  assert_int_equal(jobq_enqueue(q, "1.9.2", "mr-brain", "{}", JOBQ_ON_DEMAND, 3, &od, &created), 0);
  /* on-demand first (the receiving series' one is not eligible), then the oldest auto */
  assert_int_equal(jobq_claim(q, 200, sched_pick, NULL, &j), 0);
  assert_int_equal(j.id, od.id);
  assert_int_equal(j.state, JOBQ_RUNNING);
  assert_int_equal(j.attempts, 1);
  assert_int_equal(jobq_claim(q, 200, sched_pick, NULL, &j), 0);
  assert_int_equal(j.id, a1.id);
  assert_int_equal(jobq_claim(q, 200, sched_pick, NULL, &j), 0);
  assert_int_equal(j.id, a2.id);
  assert_int_equal(jobq_claim(q, 200, sched_pick, NULL, &j), TP_ENOENT);
  /* one running job per (series, profile): a second params set of 1.9.1 ct-bone waits */
  struct jobq_job p2;
  assert_int_equal(jobq_enqueue(q, "1.9.1", "ct-bone", "{\"seed_mm\":[1,2,3]}", JOBQ_ON_DEMAND, 4, &p2, &created), 0);
  assert_int_equal(jobq_claim(q, 200, sched_pick, NULL, &j), TP_ENOENT);
  /* a retry waits for next_try_at, keeps its attempts */
  assert_int_equal(jobq_retry(q, a1.id, 137, "killed", 300, 0), 0);
  assert_int_equal(jobq_get(q, a1.id, &j), 0);
  assert_int_equal(j.state, JOBQ_QUEUED);
  assert_int_equal(j.attempts, 1);
  assert_string_equal(j.reason, "killed");
  assert_int_equal(jobq_claim(q, 250, sched_pick, NULL, &j), 0);  /* 1.9.1's other job now */
  assert_int_equal(j.id, p2.id);
  assert_int_equal(jobq_finish(q, p2.id, JOBQ_FAILED, 81, "TP_ESEED: outside", 251, NULL), 0);
  assert_int_equal(jobq_claim(q, 299, sched_pick, NULL, &j), TP_ENOENT);
  assert_int_equal(jobq_claim(q, 300, sched_pick, NULL, &j), 0);
  assert_int_equal(j.id, a1.id);
  assert_int_equal(j.attempts, 2);
  /* uncount: a stop interrupted it */
  assert_int_equal(jobq_retry(q, a1.id, 137, "stop", 0, 1), 0);
  assert_int_equal(jobq_get(q, a1.id, &j), 0);
  assert_int_equal(j.attempts, 1);
  /* the receiving series' job runs once it is stable */
  sweep(2000);
  assert_int_equal(jobq_claim(q, 2000, sched_pick, NULL, &j), 0);
  assert_int_equal(j.id, rx.id);
}

/* The candidates of a claim: how many, and the newest auto job's created_at among them. */
struct seen { size_t n; double newest; int od; };
static int see(void *arg, const struct jobq_job *v, size_t n)
{
  struct seen *s = arg;
  s->n = n;
  for (size_t i = 0; i < n; i++) {
    if (v[i].cls == JOBQ_AUTO && v[i].created_at > s->newest) s->newest = v[i].created_at;
    if (v[i].cls == JOBQ_ON_DEMAND) s->od++;
  }
  return -1;
}

/* A queue longer than the candidates a claim hands over (256): the on-demand job, the oldest and
 * the newest auto jobs are among them, each once. */
static void claim_long_queue(void **state)
{
  (void)state;
  char se[32], sop[40];
  for (int i = 0; i < 400; i++) {
    snprintf(se, sizeof se, "1.8.%d", i);
    snprintf(sop, sizeof sop, "1.8.%d.1", i);
    put(se, sop, 10);
  }
  sweep(100);
  struct jobq_job j;
  int created;
  for (int i = 0; i < 400; i++) {
    snprintf(se, sizeof se, "1.8.%d", i);
    assert_int_equal(jobq_enqueue(q, se, "ct-bone", "{}", i == 7 ? JOBQ_ON_DEMAND : JOBQ_AUTO, 1 + i, &j, &created), 0);
  }
  struct seen s = {0, 0, 0};
  assert_int_equal(jobq_claim(q, 500, see, &s, &j), TP_ENOENT);
  assert_int_equal(s.n, 256);
  assert_int_equal(s.od, 1);
  assert_true(s.newest == 400);
  /* a short queue: all of it */
  for (int i = 0; i < 200; i++) {
    snprintf(se, sizeof se, "1.8.%d", i);
    assert_int_equal(jobq_claim(q, 500, sched_pick, NULL, &j), 0);
  }
  s = (struct seen){0, 0, 0};
  assert_int_equal(jobq_claim(q, 500, see, &s, &j), TP_ENOENT);
  assert_int_equal(s.n, 200);
  assert_true(s.newest == 400);
}

static int count_job(void *arg, const struct jobq_job *j)
{
  (void)j;
  (*(int *)arg)++;
  return 0;
}

static void finish_result_stale_recover(void **state)
{
  (void)state;
  put("1.8.1", "1.8.1.1", 10);
  sweep(100);
  struct jobq_job j, k;
  int created;
  assert_int_equal(jobq_enqueue(q, "1.8.1", "ct-bone", "{}", JOBQ_AUTO, 1, &j, &created), 0);
  assert_int_equal(jobq_claim(q, 200, sched_pick, NULL, &k), 0);
  assert_int_equal(jobq_set_pid(q, k.id, 4242), 0);
  assert_int_equal(jobq_progress(q, k.id, "segment", 0.25), 0);
  assert_int_equal(jobq_get(q, k.id, &k), 0);
  assert_int_equal(k.pid, 4242);
  assert_string_equal(k.stage, "segment");
  assert_true(k.fraction == 0.25);
  struct jobq_result r;
  memset(&r, 0, sizeof r);
  strcpy(r.series_uid, "1.8.1");
  strcpy(r.profile, "ct-bone");
  r.nfiles = 2;
  strcpy(r.files[0].kind, "mask");
  strcpy(r.files[0].path, "results/1.8.1/ct-bone/mask.nii.gz");
  r.files[0].size = 100;
  strcpy(r.files[0].hash, "0123456789abcdef0123456789abcdef");
  strcpy(r.files[1].kind, "mesh");
  strcpy(r.files[1].path, "results/1.8.1/ct-bone/mesh.vtu");
  r.files[1].size = 200;
  strcpy(r.files[1].hash, "fedcba9876543210fedcba9876543210");
  assert_int_equal(jobq_finish(q, k.id, JOBQ_DONE, 0, "", 300, &r), 0);
  assert_int_equal(jobq_get(q, k.id, &k), 0);
  assert_int_equal(k.state, JOBQ_DONE);
  assert_true(k.fraction == 1.0);
  struct jobq_result g;
  assert_int_equal(jobq_result_get(q, "1.8.1", "ct-bone", &g), 0);
  assert_int_equal(g.job_id, k.id);
  assert_int_equal(g.nfiles, 2);
  assert_int_equal(g.stale, 0);
  assert_true(g.input_last_at == 10);
  assert_string_equal(g.files[1].kind, "mesh");
  assert_int_equal(g.files[1].size, 200);
  assert_int_equal(jobq_result_get(q, "1.8.1", "mr-brain", &g), TP_ENOENT);
  /* a late instance: stale at once (the series' last_instance_at is newer), flagged by the sweep */
  put("1.8.1", "1.8.1.2", 400);
  assert_int_equal(jobq_result_get(q, "1.8.1", "ct-bone", &g), 0);
  assert_int_equal(g.stale, 1);
  assert_int_equal(jobq_mark_stale(q, "1.8.1", 400), 0);
  /* a finish of the recomputation clears it */
  sweep(1000);
  assert_int_equal(jobq_enqueue(q, "1.8.1", "ct-bone", "{}", JOBQ_AUTO, 1001, &j, &created), 0);
  assert_int_equal(created, 1);
  assert_int_equal(jobq_claim(q, 1002, sched_pick, NULL, &k), 0);
  /* the server dies here: recovery requeues it with its attempt counted */
  int seen = 0;
  assert_int_equal(jobq_recover(q, 1003, count_job, &seen), 0);
  assert_int_equal(seen, 1);
  assert_int_equal(jobq_get(q, k.id, &k), 0);
  assert_int_equal(k.state, JOBQ_QUEUED);
  assert_int_equal(k.attempts, 1);
  assert_int_equal(k.pid, 0);
  assert_int_equal(jobq_claim(q, 1004, sched_pick, NULL, &k), 0);
  assert_int_equal(k.attempts, 2);
  assert_int_equal(jobq_finish(q, k.id, JOBQ_DONE, 0, "", 1005, &r), 0);
  assert_int_equal(jobq_result_get(q, "1.8.1", "ct-bone", &g), 0);
  assert_int_equal(g.stale, 0);
  assert_true(g.input_last_at == 400);
  /* state survives a reopen */
  jobq_close(q);
  assert_int_equal(jobq_sqlite_open(dbpath, &q, err, sizeof err), 0);
  assert_int_equal(jobq_get(q, k.id, &k), 0);
  assert_int_equal(k.state, JOBQ_DONE);
  int64_t by[5];
  assert_int_equal(jobq_counts(q, by), 0);
  assert_int_equal(by[JOBQ_DONE], 2);
  assert_int_equal(by[JOBQ_QUEUED] + by[JOBQ_RUNNING] + by[JOBQ_FAILED] + by[JOBQ_CANCELLED], 0);
  int n = 0;
  assert_int_equal(jobq_list(q, JOBQ_DONE, "1.8.1", 10, count_job, &n), 0);
  assert_int_equal(n, 2);
  n = 0;
  assert_int_equal(jobq_list(q, -1, NULL, 10, count_job, &n), 0);
  assert_int_equal(n, 2);
}

static void cancel_running_and_access_log(void **state)
{
  (void)state;
  put("1.7.1", "1.7.1.1", 10);
  sweep(100);
  struct jobq_job j, k;
  int created;
  assert_int_equal(jobq_enqueue(q, "1.7.1", "ct-bone", "{}", JOBQ_ON_DEMAND, 1, &j, &created), 0);
  assert_int_equal(jobq_claim(q, 200, sched_pick, NULL, &k), 0);
  assert_int_equal(jobq_cancel(q, k.id, 201, &k), 0);
  assert_int_equal(k.state, JOBQ_RUNNING);  /* the pool kills it, then finishes it */
  assert_int_equal(k.cancel_requested, 1);
  assert_int_equal(jobq_finish(q, k.id, JOBQ_CANCELLED, 137, "cancelled by request", 202, NULL), 0);
  assert_int_equal(jobq_get(q, k.id, &k), 0);
  assert_int_equal(k.state, JOBQ_CANCELLED);
  assert_int_equal(jobq_cancel(q, 999999, 203, &k), TP_ENOENT);
  struct jobq_access a[3];
  memset(a, 0, sizeof a);
  for (int i = 0; i < 3; i++) {
    a[i].at = 300 + i;
    strcpy(a[i].route, "mesh");
    strcpy(a[i].series_uid, "1.7.1");
    strcpy(a[i].profile, "ct-bone");
    strcpy(a[i].requester, "127.0.0.1");
    a[i].status = i ? 200 : 202;
    a[i].bytes = 1000 * i;
    a[i].latency_ms = 1.5;
  }
  assert_int_equal(jobq_log_access(q, a, 3), 0);
  sqlite3 *db;
  assert_int_equal(sqlite3_open(dbpath, &db), SQLITE_OK);
  sqlite3_stmt *st;
  assert_int_equal(sqlite3_prepare_v2(db, "SELECT count(*), sum(bytes), max(status) FROM access_log WHERE route = 'mesh'", -1, &st, NULL), SQLITE_OK);
  assert_int_equal(sqlite3_step(st), SQLITE_ROW);
  assert_int_equal(sqlite3_column_int(st, 0), 3);
  assert_int_equal(sqlite3_column_int(st, 1), 3000);
  assert_int_equal(sqlite3_column_int(st, 2), 202);
  sqlite3_finalize(st);
  sqlite3_close(db);
}

static void sched_plain_order(void **state)
{
  (void)state;
  struct jobq_job v[4];
  memset(v, 0, sizeof v);
  v[0].id = 1; v[0].cls = JOBQ_AUTO; v[0].created_at = 1;
  v[1].id = 2; v[1].cls = JOBQ_ON_DEMAND; v[1].created_at = 5;
  v[2].id = 3; v[2].cls = JOBQ_ON_DEMAND; v[2].created_at = 4;
  v[3].id = 4; v[3].cls = JOBQ_AUTO; v[3].created_at = 0;
  assert_int_equal(sched_pick(NULL, v, 4), 2);  /* the oldest on-demand */
  assert_int_equal(sched_pick(NULL, v, 1), 0);
  v[1].cls = v[2].cls = JOBQ_AUTO;
  assert_int_equal(sched_pick(NULL, v, 4), 3);  /* then the oldest */
  assert_int_equal(sched_pick(NULL, v, 0), -1);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test_setup_teardown(enqueue_joins, setup, teardown),
    cmocka_unit_test_setup_teardown(claim_order, setup, teardown),
    cmocka_unit_test_setup_teardown(job_takes_series_urgency, setup, teardown),
    cmocka_unit_test_setup_teardown(claim_long_queue, setup, teardown),
    cmocka_unit_test_setup_teardown(finish_result_stale_recover, setup, teardown),
    cmocka_unit_test_setup_teardown(cancel_running_and_access_log, setup, teardown),
    cmocka_unit_test(sched_plain_order),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
