/* Unit tests for the SQLite index (server/idx_sqlite.c): insert, duplicate, replace, the
 * stable sweep and a late instance reopening a series, group commit with several threads,
 * reopen after close (the state is in the file), the schema version check, and the WAL flush
 * off the commit path: a put is not answered before the syncer flushed the WAL (through a live
 * descriptor of index.sqlite-wal) and is after; a failed flush fails the put (TP_EUNFLUSHED) and
 * every later write but a removal, until the index is reopened. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <pthread.h>
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#include <cmocka.h>

#include "idx_sqlite.h"
#include "tp_err.h"
#include "tp_test.h"

static char dir[64];
static char dbpath[128];
static char err[512];

static int setup(void **state)
{
  (void)state;
  if (tp_test_mkdtemp(dir, sizeof dir, "idx-test")) return -1;
  snprintf(dbpath, sizeof dbpath, "%s/index.sqlite", dir);
  return 0;
}

static int teardown(void **state)
{
  (void)state;
  return tp_test_rmtree(dir);
}

static void make_row(struct idx_instance *in, const char *series, const char *sop, const char *hash, double t)
{
  memset(in, 0, sizeof *in);
  in->patient_id = "P1";
  in->patient_name = "Doe^Jane";
  in->study_uid = "1.2.3";
  in->study_date = "20260101";
  in->series_uid = series;
  in->modality = "CT";
  in->has_series_number = 1;
  in->series_number = 2;
  in->sop_uid = sop;
  in->sop_class_uid = "1.2.840.10008.5.1.4.1.1.2";
  in->transfer_syntax_uid = "1.2.840.10008.1.2.1";
  in->has_instance_number = 1;
  in->instance_number = 7;
  in->image_position = "1\\2\\3";
  in->rows = 512;
  in->columns = 512;
  in->path = "dicom/1.2.3/x/y.dcm";
  in->size = 1000;
  in->hash = hash;
  in->received_at = t;
}

/* One value from the file through an independent connection (what other tools see). */
static long long q1(const char *sql)
{
  sqlite3 *db;
  sqlite3_stmt *st;
  long long v = -1;
  assert_int_equal(sqlite3_open_v2(dbpath, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
  assert_int_equal(sqlite3_prepare_v2(db, sql, -1, &st, NULL), SQLITE_OK);
  if (sqlite3_step(st) == SQLITE_ROW) v = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  sqlite3_close(db);
  return v;
}

static void insert_find_counts(void **state)
{
  (void)state;
  struct idx *ix;
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), 0);
  struct idx_instance in;
  make_row(&in, "1.2.3.4", "1.2.3.4.5", "aa", 1000.0);
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), 0);
  make_row(&in, "1.2.3.4", "1.2.3.4.6", "bb", 1001.0);
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), 0);
  struct idx_found f;
  assert_int_equal(idx_find(ix, "1.2.3.4.5", &f), 0);
  assert_string_equal(f.hash, "aa");
  assert_string_equal(f.series_uid, "1.2.3.4");
  assert_int_equal(idx_find(ix, "9.9", &f), TP_ENOENT);
  struct idx_counts c;
  assert_int_equal(idx_counts(ix, &c), 0);
  assert_int_equal(c.patients, 1);
  assert_int_equal(c.studies, 1);
  assert_int_equal(c.series, 1);
  assert_int_equal(c.instances, 2);
  /* a second insert of the same SOP is refused, nothing changes */
  make_row(&in, "1.2.3.4", "1.2.3.4.5", "cc", 1002.0);
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), TP_EEXIST);
  assert_int_equal(idx_find(ix, "1.2.3.4.5", &f), 0);
  assert_string_equal(f.hash, "aa");
  /* replace updates the row; the series count stays */
  assert_int_equal(idx_put(ix, &in, IDX_PUT_REPLACE, err, sizeof err), 0);
  assert_int_equal(idx_find(ix, "1.2.3.4.5", &f), 0);
  assert_string_equal(f.hash, "cc");
  make_row(&in, "1.2.3.4", "7.7.7", "dd", 1003.0);
  assert_int_equal(idx_put(ix, &in, IDX_PUT_REPLACE, err, sizeof err), TP_ENOENT);
  idx_close(ix);
  assert_int_equal(q1("SELECT instance_count FROM series WHERE series_uid = '1.2.3.4'"), 2);
  assert_int_equal(q1("SELECT count(*) FROM instances"), 2);
  assert_int_equal(q1("SELECT rows FROM instances WHERE sop_uid = '1.2.3.4.6'"), 512);
  assert_int_equal(q1("SELECT PRAGMA_user_version FROM (SELECT user_version AS PRAGMA_user_version FROM pragma_user_version)"), 6);
}

static void sweep_and_reopen(void **state)
{
  (void)state;
  struct idx *ix;
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), 0);
  struct idx_instance in;
  make_row(&in, "1.2.5", "1.2.5.1", "aa", 100.0);
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), 0);
  make_row(&in, "1.2.6", "1.2.6.1", "bb", 150.0);
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), 0);
  struct idx_stable *st;
  size_t n;
  /* at t=140 with age 30: only 1.2.5 (last at 100) is old enough */
  assert_int_equal(idx_sweep(ix, 140.0, 30.0, &st, &n), 0);
  assert_int_equal(n, 1);
  assert_string_equal(st[0].series_uid, "1.2.5");
  assert_int_equal(st[0].instances, 1);
  free(st);
  /* a second sweep finds nothing new */
  assert_int_equal(idx_sweep(ix, 141.0, 30.0, &st, &n), 0);
  assert_int_equal(n, 0);
  free(st);
  idx_close(ix);
  assert_int_equal(q1("SELECT count(*) FROM series WHERE series_uid = '1.2.5' AND state = 'stable' AND stable_at = 140"), 1);
  assert_int_equal(q1("SELECT count(*) FROM series WHERE series_uid = '1.2.6' AND state = 'receiving'"), 1);

  /* restart: the state is in the file, so a sweep after reopening re-arms 1.2.6 */
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), 0);
  assert_int_equal(idx_sweep(ix, 200.0, 30.0, &st, &n), 0);
  assert_int_equal(n, 1);
  assert_string_equal(st[0].series_uid, "1.2.6");
  free(st);
  /* a late instance reopens a stable series */
  make_row(&in, "1.2.5", "1.2.5.2", "cc", 300.0);
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), 0);
  idx_close(ix);
  assert_int_equal(q1("SELECT count(*) FROM series WHERE series_uid = '1.2.5' AND state = 'receiving' "
                      "AND stable_at IS NULL AND last_instance_at = 300 AND instance_count = 2"), 1);
}

struct worker { struct idx *ix; int id; int n; int failures; };

static void *put_many(void *arg)
{
  struct worker *w = arg;
  char sop[64], series[64], hash[16];
  char e[256];
  for (int i = 0; i < w->n; i++) {
    struct idx_instance in;
    snprintf(series, sizeof series, "1.9.%d", w->id);
    snprintf(sop, sizeof sop, "1.9.%d.%d", w->id, i);
    snprintf(hash, sizeof hash, "h%d", i);
    make_row(&in, series, sop, hash, 10.0 + i);
    if (idx_put(w->ix, &in, IDX_PUT_NEW, e, sizeof e) != 0) w->failures++;
  }
  return NULL;
}

static void group_commit_threads(void **state)
{
  (void)state;
  struct idx *ix;
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), 0);
  enum { T = 8, N = 50 };
  pthread_t th[T];
  struct worker w[T];
  long before = idx_sqlite_commits(ix);
  for (int t = 0; t < T; t++) {
    w[t] = (struct worker){ix, t, N, 0};
    assert_int_equal(pthread_create(&th[t], NULL, put_many, &w[t]), 0);
  }
  for (int t = 0; t < T; t++) {
    pthread_join(th[t], NULL);
    assert_int_equal(w[t].failures, 0);
  }
  long commits = idx_sqlite_commits(ix) - before;
  /* every row committed, in fewer transactions than rows: concurrent writers were grouped */
  struct idx_counts c;
  assert_int_equal(idx_counts(ix, &c), 0);
  assert_int_equal(c.instances, T * N);
  assert_int_equal(c.series, T);
  assert_true(commits >= 1);
  assert_true(commits < T * N);
  print_message("group commit: %d rows in %ld transactions\n", T * N, commits);
  idx_close(ix);
  assert_int_equal(q1("SELECT count(*) FROM instances"), T * N);
  assert_int_equal(q1("SELECT sum(instance_count) FROM series"), T * N);
}

static long long file_size(const char *path)
{
  struct stat sb;
  return stat(path, &sb) == 0 ? (long long)sb.st_size : -1;
}

/* In WAL mode the database file grows only when a checkpoint copies pages back: with the
 * index still open and idle, the checkpointer thread must have done so within a second or two. */
static void checkpoints_off_the_commit_path(void **state)
{
  (void)state;
  struct idx *ix;
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), 0);
  long long before = file_size(dbpath);
  char sop[64], hash[16];
  for (int i = 0; i < 300; i++) {
    struct idx_instance in;
    snprintf(sop, sizeof sop, "1.8.%d", i);
    snprintf(hash, sizeof hash, "h%d", i);
    make_row(&in, "1.8", sop, hash, 10.0 + i);
    assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), 0);
  }
  long long after = before;
  for (int k = 0; k < 40 && after <= before; k++) {
    usleep(100 * 1000);
    after = file_size(dbpath);
  }
  assert_true(after > before);
  idx_close(ix);
  assert_int_equal(q1("SELECT count(*) FROM instances"), 300);
}

static void rejects_newer_schema_and_garbage(void **state)
{
  (void)state;
  struct idx *ix;
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), 0);
  idx_close(ix);
  sqlite3 *db;
  /* an index of version 1 (SHA-256 hashes) is migrated to the current version in place, and says where it came from */
  assert_int_equal(sqlite3_open(dbpath, &db), SQLITE_OK);
  assert_int_equal(sqlite3_exec(db, "PRAGMA user_version = 1", NULL, NULL, NULL), SQLITE_OK);
  sqlite3_close(db);
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), 0);
  assert_int_equal(idx_schema_from(ix), 1);
  idx_close(ix);
  assert_int_equal(q1("SELECT user_version FROM pragma_user_version"), 6);
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), 0);
  assert_int_equal(idx_schema_from(ix), 6);
  idx_close(ix);
  /* a version-5 index (without the urgency and requested-time columns of version 6) gets them in
   * place; its rows keep their data and read as without urgency or time */
  assert_int_equal(sqlite3_open(dbpath, &db), SQLITE_OK);
  assert_int_equal(sqlite3_exec(db, "INSERT INTO series(series_uid, study_pk, last_instance_at) VALUES('9.9.5', 1, 5);"
                                    "ALTER TABLE series DROP COLUMN urgency; ALTER TABLE series DROP COLUMN wanted_at;"
                                    "ALTER TABLE jobs DROP COLUMN urgency; ALTER TABLE jobs DROP COLUMN wanted_at;"
                                    "PRAGMA user_version = 5", NULL, NULL, NULL), SQLITE_OK);
  sqlite3_close(db);
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), 0);
  assert_int_equal(idx_schema_from(ix), 5);
  idx_close(ix);
  assert_int_equal(q1("SELECT count(*) FROM pragma_table_info('series') WHERE name IN ('urgency', 'wanted_at')"), 2);
  assert_int_equal(q1("SELECT count(*) FROM pragma_table_info('jobs') WHERE name IN ('urgency', 'wanted_at')"), 2);
  assert_int_equal(q1("SELECT last_instance_at FROM series WHERE series_uid = '9.9.5'"), 5);   /* kept */
  assert_int_equal(q1("SELECT count(*) FROM series WHERE urgency = '' AND wanted_at IS NULL"), 1);
  assert_int_equal(q1("SELECT user_version FROM pragma_user_version"), 6);
  /* a version-4 index (without the columns and the table of version 5) gets them in place */
  assert_int_equal(sqlite3_open(dbpath, &db), SQLITE_OK);
  assert_int_equal(sqlite3_exec(db, "ALTER TABLE instances DROP COLUMN pixel_spacing;"
                                    "ALTER TABLE instances DROP COLUMN image_orientation;"
                                    "ALTER TABLE access_log DROP COLUMN token_name; DROP TABLE tokens;"
                                    "PRAGMA user_version = 4", NULL, NULL, NULL), SQLITE_OK);
  sqlite3_close(db);
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), 0);
  assert_int_equal(idx_schema_from(ix), 4);
  idx_close(ix);
  assert_int_equal(q1("SELECT count(*) FROM pragma_table_info('instances') WHERE name IN "
                      "('pixel_spacing', 'image_orientation')"), 2);
  assert_int_equal(q1("SELECT count(*) FROM pragma_table_info('access_log') WHERE name = 'token_name'"), 1);
  assert_int_equal(q1("SELECT count(*) FROM sqlite_master WHERE name = 'tokens'"), 1);
  assert_int_equal(q1("SELECT user_version FROM pragma_user_version"), 6);
  assert_int_equal(sqlite3_open(dbpath, &db), SQLITE_OK);
  assert_int_equal(sqlite3_exec(db, "PRAGMA user_version = 99", NULL, NULL, NULL), SQLITE_OK);
  sqlite3_close(db);
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), TP_EDB);
  assert_null(ix);
  assert_non_null(strstr(err, "newer"));

  char junk[160];
  snprintf(junk, sizeof junk, "%s/junk.sqlite", dir);
  FILE *f = fopen(junk, "wb");
  assert_non_null(f);
  for (int i = 0; i < 4096; i++) fputc('x', f);
  fclose(f);
  assert_int_equal(idx_sqlite_open(junk, &ix, err, sizeof err), TP_EDB);
  assert_null(ix);
}

/* The sync hook: counts calls, checks that the descriptor is the live WAL's inode, and blocks
 * until released (then flushes for real), or fails when told to. */
static struct {
  pthread_mutex_t mu;
  pthread_cond_t cv;
  int calls, release, fail, fd_live, fd_dead;
} hk = {PTHREAD_MUTEX_INITIALIZER, PTHREAD_COND_INITIALIZER, 0, 0, 0, 0, 0};

static int sync_hook(void *arg, int fd)
{
  (void)arg;
  char wal[160];
  struct stat a, b;
  snprintf(wal, sizeof wal, "%s-wal", dbpath);
  int live = fstat(fd, &a) == 0 && stat(wal, &b) == 0 && a.st_ino == b.st_ino && a.st_dev == b.st_dev;
  pthread_mutex_lock(&hk.mu);
  hk.calls++;
  if (live) hk.fd_live++; else hk.fd_dead++;
  pthread_cond_broadcast(&hk.cv);
  while (!hk.release && !hk.fail) pthread_cond_wait(&hk.cv, &hk.mu);
  int fail = hk.fail;
  pthread_mutex_unlock(&hk.mu);
  if (fail) return TP_EIO;
  return fdatasync(fd) == 0 ? 0 : TP_EIO;
}

struct put_one { struct idx *ix; const char *sop; int rc, returned; };

static void *put_one_main(void *arg)
{
  struct put_one *p = arg;
  struct idx_instance in;
  char e[256];
  make_row(&in, "1.2.3.9", p->sop, "h", 100.0);
  int rc = idx_put(p->ix, &in, IDX_PUT_NEW, e, sizeof e);
  pthread_mutex_lock(&hk.mu);
  p->rc = rc;
  p->returned = 1;
  pthread_cond_broadcast(&hk.cv);
  pthread_mutex_unlock(&hk.mu);
  return NULL;
}

/* waits (at most 10 s) until the hook was called n times; returns the count */
static int wait_calls(int n)
{
  struct timespec until;
  clock_gettime(CLOCK_REALTIME, &until);
  until.tv_sec += 10;
  pthread_mutex_lock(&hk.mu);
  while (hk.calls < n && pthread_cond_timedwait(&hk.cv, &hk.mu, &until) == 0) {}
  int c = hk.calls;
  pthread_mutex_unlock(&hk.mu);
  return c;
}

static void acked_only_after_wal_sync(void **state)
{
  (void)state;
  struct idx *ix;
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), 0);
  idx_sqlite_set_sync_hook(ix, sync_hook, NULL);
  hk.calls = hk.release = hk.fail = hk.fd_live = hk.fd_dead = 0;
  long syncs0 = idx_sqlite_wal_syncs(ix);
  struct put_one p = {ix, "1.2.3.9.1", -1, 0};
  pthread_t t;
  assert_int_equal(pthread_create(&t, NULL, put_one_main, &p), 0);
  assert_int_equal(wait_calls(1), 1);
  /* the row is committed (the reader sees it) and its flush is in progress: not answered */
  struct idx_found f;
  assert_int_equal(idx_find(ix, "1.2.3.9.1", &f), 0);
  usleep(200 * 1000);
  pthread_mutex_lock(&hk.mu);
  assert_int_equal(p.returned, 0);
  hk.release = 1;
  pthread_cond_broadcast(&hk.cv);
  pthread_mutex_unlock(&hk.mu);
  pthread_join(t, NULL);
  assert_int_equal(p.returned, 1);
  assert_int_equal(p.rc, 0);
  assert_true(idx_sqlite_wal_syncs(ix) > syncs0);
  assert_int_equal(hk.fd_dead, 0);
  assert_true(hk.fd_live >= 1);
  /* a failed flush: the put committed (readers see it) but is not acknowledged, and every later
   * write but a removal is refused (sticky), with idx_status saying why */
  char why[512];
  assert_int_equal(idx_status(ix, why, sizeof why), 0);
  pthread_mutex_lock(&hk.mu);
  hk.fail = 1;
  pthread_mutex_unlock(&hk.mu);
  struct idx_instance in;
  make_row(&in, "1.2.3.9", "1.2.3.9.2", "h", 101.0);
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), TP_EUNFLUSHED);
  assert_int_equal(idx_find(ix, "1.2.3.9.2", &f), 0);
  assert_int_equal(idx_status(ix, why, sizeof why), TP_EIO);
  assert_non_null(strstr(why, "restarted"));
  make_row(&in, "1.2.3.9", "1.2.3.9.3", "h", 102.0);
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), TP_EIO);
  assert_non_null(strstr(err, "restarted"));
  assert_int_equal(idx_find(ix, "1.2.3.9.3", &f), TP_ENOENT);
  assert_int_equal(idx_set_file(ix, "1.2.3.9.1", 5, "ab"), TP_EIO);
  /* the refused instance's row can be taken back */
  assert_int_equal(idx_remove(ix, "1.2.3.9.2"), 0);
  assert_int_equal(idx_find(ix, "1.2.3.9.2", &f), TP_ENOENT);
  idx_sqlite_set_sync_hook(ix, NULL, NULL);
  idx_close(ix);
  /* reopened (the start-up checkpoint puts the WAL into the database file): takes writes again,
   * holds the acknowledged row, not the removed one */
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), 0);
  assert_int_equal(idx_status(ix, why, sizeof why), 0);
  assert_int_equal(idx_find(ix, "1.2.3.9.1", &f), 0);
  assert_int_equal(idx_find(ix, "1.2.3.9.2", &f), TP_ENOENT);
  make_row(&in, "1.2.3.9", "1.2.3.9.3", "h", 103.0);
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), 0);
  idx_close(ix);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test_setup_teardown(insert_find_counts, setup, teardown),
    cmocka_unit_test_setup_teardown(sweep_and_reopen, setup, teardown),
    cmocka_unit_test_setup_teardown(group_commit_threads, setup, teardown),
    cmocka_unit_test_setup_teardown(checkpoints_off_the_commit_path, setup, teardown),
    cmocka_unit_test_setup_teardown(rejects_newer_schema_and_garbage, setup, teardown),
    cmocka_unit_test_setup_teardown(acked_only_after_wal_sync, setup, teardown),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
