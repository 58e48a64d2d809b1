/* idx_sqlite: the index in SQLite (see idx.h, idx_sqlite.h).
 *
 * DESIGN. Two connections. The writer belongs to one committer thread; every write (an
 * instance, a stable sweep, a recovery fix, a delete) is a request queued to it, and the caller
 * sleeps until its request is committed AND its WAL frames are on disk. The committer takes all
 * queued requests at once, runs them in one transaction (each inside its own SAVEPOINT, so one
 * failing request does not fail the others) and commits (group commit); while it works, new
 * requests queue up and form the next batch, so the batch size adapts to the load.
 * The WAL flush is not inside COMMIT: the writer runs journal_mode=WAL with synchronous=NORMAL,
 * so COMMIT only writes the frames (page cache) and returns. Every successful commit gets a
 * sequence number (committed); an idle syncer thread (NSYNCERS of them) takes the newest
 * committed sequence not yet covered by a started flush, calls fdatasync on a dup of the
 * project's own descriptor of index.sqlite-wal (fsync acts on the inode; before each flush the
 * path's st_dev/st_ino are compared with the descriptor's and it is reopened on a mismatch, so it
 * is always the live WAL; the writer connection stays open, so SQLite never deletes it), then
 * publishes synced = max(synced, that sequence). A request is answered only when synced >= its
 * commit's sequence. So the committer commits batch N+1 while batch N's WAL flush is in progress,
 * one flush covers every batch committed before it started, and a commit that lands during a
 * flush gets a flush of its own at once instead of waiting for that one to end (with one syncer
 * it did wait, and gained nothing at 4 associations). Concurrent flushes of one file
 * are merged by the block layer.
 * Power loss: SQLite writes a commit's frames (ending with the commit frame) before COMMIT
 * returns; the flush that publishes synced >= N started after commit N returned, so it covers
 * all of N's frames (and everything before). After a power loss SQLite replays the WAL's valid
 * prefix (frames with matching salts and checksums up to the last commit frame): every
 * acknowledged commit is in it; a commit not yet flushed may be lost, but it was never
 * acknowledged (and in WAL mode a lost tail never corrupts the database). If a WAL flush fails,
 * the index stops taking writes (sticky): a failed fsync may have dropped the dirty pages (the
 * kernel marks them clean), a later successful one proves nothing, and every later commit would
 * be chained after frames a power loss can take away. The writes that were waiting for it were
 * committed and are visible, but are answered TP_EUNFLUSHED (ingest refuses those instances and
 * removes their rows and files); every later write is answered TP_EIO, except removals, which
 * still commit (unflushed: a lost one only leaves a row without its file, which start-up
 * recovery removes). idx_status reports it (health answers 503), the server stops without its
 * clean-stop marker, and the next open's TRUNCATE checkpoint copies the WAL (read through the
 * cache, where those frames still are) into the database file and fsyncs it.
 * Checkpoints rely on SQLite's own ordering, which holds for synchronous=NORMAL and FULL alike
 * (https://www.sqlite.org/pragma.html#pragma_synchronous: "the WAL file is synchronized before
 * each checkpoint and the database file is synchronized after each completed checkpoint and the
 * WAL file header is synchronized when a WAL file begins to be reused after a checkpoint"): a
 * checkpoint never copies a frame into the database before that frame is on disk in the WAL, and
 * the WAL is only restarted after the database was synced. They are taken off the commit path:
 * automatic checkpoints are off on the writer, and a checkpointer thread with its own connection
 * (synchronous=FULL) runs PASSIVE checkpoints, woken when the WAL passes CKPT_PAGES pages or
 * every second. On a large index a checkpoint writes pages scattered over the file; done inside
 * COMMIT it would stall every association waiting on that batch.
 * Every writer waits for its sync (idx.h: durable on return), the stable sweep too: it costs the
 * ingest path nothing (the committer does not wait), and a series announced stable never reverts
 * to receiving after a power loss.
 * A reader connection, guarded by a mutex, serves lookups and counts; in WAL mode it never
 * blocks the writer. It may see a row committed but not yet synced; ingest holds the SOP's stripe
 * lock until the put returned (synced), so no duplicate of such a row is answered meanwhile.
 * The REST API's queries (studies, series, instances) have a pool of reader connections of
 * their own: see "the read-only queries of the REST API" below. */
#include "idx_sqlite.h"

#include "log.h"
#include "schema.h"
#include "tp_err.h"

#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <sqlite3.h>
#include <stdint.h>
#include <sys/stat.h>
#include <unistd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define STUDY_SLOTS 65536         /* writes' marks per study (see "read-only queries") */
#define AGG_SLOTS 4096            /* series aggregates kept per reader connection */
#define NREADERS 4                /* reader connections of the API's queries (see "read-only queries") */
#define NSYNCERS 4                /* WAL flushes that may be in progress at once (see DESIGN) */
/* what every refusal after a failed WAL flush tells the caller, and health the operator */
#define STOPPED "the index takes no writes until tetrapacsd is restarted"

enum req_kind { REQ_PUT, REQ_SWEEP, REQ_SET_FILE, REQ_REMOVE };

struct req {
  enum req_kind kind;
  const struct idx_instance *in;  /* REQ_PUT */
  const char *sop;                /* REQ_SET_FILE, REQ_REMOVE */
  int64_t size;
  const char *hash;
  enum idx_put_mode mode;
  double now, age;                /* REQ_SWEEP */
  struct idx_stable *stable;
  size_t n_stable;
  int rc;
  char msg[256];
  int done;
  uint64_t seq;                   /* its commit's sequence (0: nothing to wait for) */
  pthread_cond_t cv;              /* signalled (under mu) when done: each waiter wakes only for its own */
  struct req *next;
};

struct idx_sqlite {
  struct idx base;
  sqlite3 *w, *r;
  pthread_mutex_t rmu;            /* the reader connection */
  pthread_mutex_t mu;             /* queue */
  pthread_cond_t work_cv;
  struct req *head, *tail;
  int stopping;
  pthread_t committer;
  int started;
  long commits;
  int from_version;               /* user_version found at open (0: a new index) */
  sqlite3 *c;                     /* the checkpointer's connection */
  pthread_t checkpointer;
  int ckpt_started;
  pthread_cond_t ckpt_cv;         /* under mu */
  int wal_pages;                  /* WAL size after the last commit (under mu) */
  /* the WAL flush (see DESIGN); the counters under mu */
  uint64_t committed, synced;     /* sequence of the newest commit, of the newest flushed one */
  uint64_t flush_from;            /* the newest commit covered by a flush started so far */
  int sync_err;                   /* sticky: a WAL flush failed */
  long wal_syncs;
  pthread_cond_t sync_cv;         /* wakes the syncer */
  pthread_cond_t synced_cv;       /* broadcast when synced or sync_err changes */
  pthread_t syncer[NSYNCERS];
  int n_syncers;
  char wal_path[4200];
  pthread_mutex_t fdmu;           /* wal_fd and its identity */
  int wal_fd;                     /* O_RDONLY on the live WAL inode; each flush uses a dup */
  dev_t wal_dev;
  ino_t wal_ino;
  int (*sync_hook)(void *, int);
  void *sync_hook_arg;
  sqlite3_stmt *s_patient_pk, *s_study_pk;
  sqlite3_stmt *s_patient, *s_study, *s_series, *s_insert, *s_replace, *s_sweep;
  sqlite3_stmt *s_find, *s_counts, *s_setfile, *s_newest, *s_since, *s_remove, *s_dec;
  sqlite3_stmt *s_series_get, *s_series_files;
  struct rconn *readers;          /* NREADERS of them (the API's queries) */
  unsigned next_reader;           /* round robin of the threads' first connection */
  uint64_t generation;            /* transactions committed (atomic; idx_generation) */
  uint64_t *touched;              /* STUDY_SLOTS: the generation from which a study's series
                                   * aggregates may differ (atomic; slot = pk % STUDY_SLOTS) */
  uint64_t all_touched;           /* the same for every study (a removal, a replacement) */
  /* the batch's transaction control, prepared once (sqlite3_exec parses its SQL on every call) */
  sqlite3_stmt *s_begin, *s_commit, *s_savepoint, *s_release, *s_rollback_to;
};

static const char SQL_PATIENT[] =
  "INSERT INTO patients(patient_id, patient_name) VALUES(?1, ?2) "
  "ON CONFLICT(patient_id, patient_name) DO UPDATE SET patient_id = excluded.patient_id RETURNING pk";
/* Looked up first: an existing patient or study is not rewritten (an upsert that changes nothing
 * still rewrites its table and index pages, two more WAL frames each per commit). */
static const char SQL_PATIENT_PK[] = "SELECT pk FROM patients WHERE patient_id = ?1 AND patient_name = ?2";
static const char SQL_STUDY_PK[] = "SELECT pk FROM studies WHERE study_uid = ?1";
static const char SQL_STUDY[] =
  "INSERT INTO studies(study_uid, patient_pk, study_date, study_description, accession_number, created_at) "
  "VALUES(?1, ?2, ?3, ?4, ?5, ?6) "
  "ON CONFLICT(study_uid) DO UPDATE SET study_uid = excluded.study_uid RETURNING pk";
static const char SQL_SERIES[] =
  "INSERT INTO series(series_uid, study_pk, modality, series_number, series_description, state, "
  "last_instance_at, stable_at, instance_count, urgency, wanted_at) "
  "VALUES(?1, ?2, ?3, ?4, ?5, 'receiving', ?6, NULL, ?7, ?8, ?9) "
  "ON CONFLICT(series_uid) DO UPDATE SET state = 'receiving', stable_at = NULL, "
  /* an instance that carries the tags sets them; one without leaves them as they are */
  "urgency = CASE WHEN excluded.urgency <> '' THEN excluded.urgency ELSE series.urgency END, "
  "wanted_at = coalesce(excluded.wanted_at, series.wanted_at), "
  "last_instance_at = max(series.last_instance_at, excluded.last_instance_at), "
  "instance_count = series.instance_count + excluded.instance_count RETURNING pk";
static const char SQL_INSERT[] =
  "INSERT INTO instances(sop_uid, series_pk, sop_class_uid, transfer_syntax_uid, instance_number, "
  "image_position, rows, columns, path, size, hash, received_at, pixel_spacing, image_orientation) "
  "VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14)";
static const char SQL_REPLACE[] =
  "UPDATE instances SET series_pk = ?2, sop_class_uid = ?3, transfer_syntax_uid = ?4, "
  "instance_number = ?5, image_position = ?6, rows = ?7, columns = ?8, path = ?9, size = ?10, "
  "hash = ?11, received_at = ?12, pixel_spacing = ?13, image_orientation = ?14 WHERE sop_uid = ?1";
static const char SQL_SWEEP[] =
  "UPDATE series SET state = 'stable', stable_at = ?1 "
  "WHERE state = 'receiving' AND last_instance_at <= ?2 RETURNING series_uid, instance_count, modality, "
  "last_instance_at";
static const char SQL_SERIES_GET[] =
  "SELECT s.series_uid, t.study_uid, s.modality, s.state, s.last_instance_at, s.instance_count, "
  "s.series_description, s.series_number, s.urgency, coalesce(s.wanted_at, 0) "
  "FROM series s JOIN studies t ON t.pk = s.study_pk WHERE s.series_uid = ?1";
static const char SQL_SERIES_FILES[] =
  "SELECT i.path FROM instances i JOIN series s ON s.pk = i.series_pk WHERE s.series_uid = ?1";
static const char SQL_FIND[] =
  "SELECT i.hash, i.path, s.series_uid FROM instances i JOIN series s ON s.pk = i.series_pk "
  "WHERE i.sop_uid = ?1";
static const char SQL_COUNTS[] =
  "SELECT (SELECT count(*) FROM patients), (SELECT count(*) FROM studies), "
  "(SELECT count(*) FROM series), (SELECT count(*) FROM instances)";

static const char SQL_SETFILE[] = "UPDATE instances SET size = ?2, hash = ?3 WHERE sop_uid = ?1";
static const char SQL_REMOVE[] = "DELETE FROM instances WHERE sop_uid = ?1 RETURNING series_pk";
static const char SQL_DEC[] = "UPDATE series SET instance_count = max(instance_count - 1, 0) WHERE pk = ?1";
static const char SQL_NEWEST[] = "SELECT max(received_at) FROM instances";
static const char SQL_SINCE[] =
  "SELECT sop_uid, path, size, hash, received_at FROM instances WHERE received_at >= ?1 "
  "ORDER BY received_at DESC LIMIT ?2";

static const char *nz(const char *s) { return s ? s : ""; }

/* A text column, "" for NULL. */
static const char *col_text(sqlite3_stmt *st, int i)
{
  const unsigned char *t = sqlite3_column_text(st, i);
  return t ? (const char *)t : "";
}

static int dberr(sqlite3 *db, char *err, size_t errlen, const char *what)
{
  if (err && errlen) snprintf(err, errlen, "%s: %s", what, sqlite3_errmsg(db));
  int e = sqlite3_errcode(db);
  return (e == SQLITE_BUSY || e == SQLITE_LOCKED) ? TP_EDBBUSY : TP_EDB;
}

static int exec(sqlite3 *db, const char *sql, char *err, size_t errlen)
{
  char *m = NULL;
  if (sqlite3_exec(db, sql, NULL, NULL, &m) == SQLITE_OK) return 0;
  if (err && errlen) snprintf(err, errlen, "%s: %s", sql, m ? m : sqlite3_errmsg(db));
  sqlite3_free(m);
  return TP_EDB;
}

/* Runs a statement expected to return one row with a pk in column 0. */
static int step_pk(sqlite3_stmt *st, sqlite3_int64 *pk)
{
  int rc = sqlite3_step(st);
  if (rc == SQLITE_ROW) {
    *pk = sqlite3_column_int64(st, 0);
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {}
  }
  sqlite3_reset(st);
  return rc == SQLITE_DONE ? 0 : TP_EDB;
}

/* A SELECT for one pk: 0 and *pk if found, TP_ENOENT if not, TP_EDB on error. Resets st. */
static int find_pk(sqlite3_stmt *st, sqlite3_int64 *pk)
{
  int rc = sqlite3_step(st), ret = TP_EDB;
  if (rc == SQLITE_ROW) {
    *pk = sqlite3_column_int64(st, 0);
    ret = 0;
  } else if (rc == SQLITE_DONE) {
    ret = TP_ENOENT;
  }
  sqlite3_reset(st);
  return ret;
}

/* Before the commit that changes a study's series aggregates: the generation that commit will
 * make (the committer runs one batch at a time, so it is the current one + 1). pk < 0: every
 * study (a replacement may move an instance between series; a removal). */
static void mark_study(struct idx_sqlite *x, sqlite3_int64 pk)
{
  uint64_t next = __atomic_load_n(&x->generation, __ATOMIC_RELAXED) + 1;
  if (pk < 0) __atomic_store_n(&x->all_touched, next, __ATOMIC_RELEASE);
  else __atomic_store_n(&x->touched[(uint64_t)pk % STUDY_SLOTS], next, __ATOMIC_RELEASE);
}

static int do_put(struct idx_sqlite *x, struct req *q)
{
  const struct idx_instance *in = q->in;
  sqlite3_int64 patient, study, series;
  sqlite3_stmt *st = x->s_patient_pk;
  sqlite3_bind_text(st, 1, nz(in->patient_id), -1, SQLITE_STATIC);
  sqlite3_bind_text(st, 2, nz(in->patient_name), -1, SQLITE_STATIC);
  int f = find_pk(st, &patient);
  if (f == TP_ENOENT) {
    st = x->s_patient;
    sqlite3_bind_text(st, 1, nz(in->patient_id), -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 2, nz(in->patient_name), -1, SQLITE_STATIC);
    f = step_pk(st, &patient);
  }
  if (f) return dberr(x->w, q->msg, sizeof q->msg, "patient");

  st = x->s_study_pk;
  sqlite3_bind_text(st, 1, nz(in->study_uid), -1, SQLITE_STATIC);
  f = find_pk(st, &study);
  if (f == TP_ENOENT) {
    st = x->s_study;
    sqlite3_bind_text(st, 1, nz(in->study_uid), -1, SQLITE_STATIC);
    sqlite3_bind_int64(st, 2, patient);
    sqlite3_bind_text(st, 3, nz(in->study_date), -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 4, nz(in->study_description), -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 5, nz(in->accession_number), -1, SQLITE_STATIC);
    sqlite3_bind_double(st, 6, in->received_at);
    f = step_pk(st, &study);
  }
  if (f) return dberr(x->w, q->msg, sizeof q->msg, "study");

  st = x->s_series;
  sqlite3_bind_text(st, 1, nz(in->series_uid), -1, SQLITE_STATIC);
  sqlite3_bind_int64(st, 2, study);
  sqlite3_bind_text(st, 3, nz(in->modality), -1, SQLITE_STATIC);
  if (in->has_series_number) sqlite3_bind_int64(st, 4, in->series_number);
  else sqlite3_bind_null(st, 4);
  sqlite3_bind_text(st, 5, nz(in->series_description), -1, SQLITE_STATIC);
  sqlite3_bind_double(st, 6, in->received_at);
  sqlite3_bind_int(st, 7, q->mode == IDX_PUT_NEW ? 1 : 0);
  sqlite3_bind_text(st, 8, nz(in->urgency), -1, SQLITE_STATIC);
  if (in->wanted_at > 0) sqlite3_bind_double(st, 9, in->wanted_at);
  else sqlite3_bind_null(st, 9);
  if (step_pk(st, &series)) return dberr(x->w, q->msg, sizeof q->msg, "series");

  st = q->mode == IDX_PUT_NEW ? x->s_insert : x->s_replace;
  sqlite3_bind_text(st, 1, nz(in->sop_uid), -1, SQLITE_STATIC);
  sqlite3_bind_int64(st, 2, series);
  sqlite3_bind_text(st, 3, nz(in->sop_class_uid), -1, SQLITE_STATIC);
  sqlite3_bind_text(st, 4, nz(in->transfer_syntax_uid), -1, SQLITE_STATIC);
  if (in->has_instance_number) sqlite3_bind_int64(st, 5, in->instance_number);
  else sqlite3_bind_null(st, 5);
  if (in->image_position && *in->image_position) sqlite3_bind_text(st, 6, in->image_position, -1, SQLITE_STATIC);
  else sqlite3_bind_null(st, 6);
  if (in->rows > 0) sqlite3_bind_int64(st, 7, in->rows); else sqlite3_bind_null(st, 7);
  if (in->columns > 0) sqlite3_bind_int64(st, 8, in->columns); else sqlite3_bind_null(st, 8);
  sqlite3_bind_text(st, 9, nz(in->path), -1, SQLITE_STATIC);
  sqlite3_bind_int64(st, 10, in->size);
  sqlite3_bind_text(st, 11, nz(in->hash), -1, SQLITE_STATIC);
  sqlite3_bind_double(st, 12, in->received_at);
  if (in->pixel_spacing && *in->pixel_spacing) sqlite3_bind_text(st, 13, in->pixel_spacing, -1, SQLITE_STATIC);
  else sqlite3_bind_null(st, 13);
  if (in->image_orientation && *in->image_orientation)
    sqlite3_bind_text(st, 14, in->image_orientation, -1, SQLITE_STATIC);
  else sqlite3_bind_null(st, 14);
  int rc = sqlite3_step(st);
  sqlite3_reset(st);
  if (rc == SQLITE_CONSTRAINT) {
    snprintf(q->msg, sizeof q->msg, "SOP Instance UID already indexed");
    return TP_EEXIST;
  }
  if (rc != SQLITE_DONE) return dberr(x->w, q->msg, sizeof q->msg, "instance");
  if (q->mode == IDX_PUT_REPLACE && sqlite3_changes(x->w) != 1) {
    snprintf(q->msg, sizeof q->msg, "no row to replace");
    return TP_ENOENT;
  }
  mark_study(x, q->mode == IDX_PUT_NEW ? study : -1);
  return 0;
}

static int do_sweep(struct idx_sqlite *x, struct req *q)
{
  sqlite3_stmt *st = x->s_sweep;
  size_t cap = 0;
  sqlite3_bind_double(st, 1, q->now);
  sqlite3_bind_double(st, 2, q->now - q->age);
  int rc;
  while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
    if (q->n_stable == cap) {
      size_t nc = cap ? cap * 2 : 16;
      struct idx_stable *p = realloc(q->stable, nc * sizeof *p);
      if (!p) { sqlite3_reset(st); return TP_ENOMEM; }
      q->stable = p;
      cap = nc;
    }
    struct idx_stable *e = &q->stable[q->n_stable++];
    snprintf(e->series_uid, sizeof e->series_uid, "%s", (const char *)sqlite3_column_text(st, 0));
    e->instances = sqlite3_column_int64(st, 1);
    snprintf(e->modality, sizeof e->modality, "%s", (const char *)sqlite3_column_text(st, 2));
    e->last_instance_at = sqlite3_column_double(st, 3);
  }
  sqlite3_reset(st);
  return rc == SQLITE_DONE ? 0 : dberr(x->w, q->msg, sizeof q->msg, "sweep");
}

static int do_set_file(struct idx_sqlite *x, struct req *q)
{
  sqlite3_stmt *st = x->s_setfile;
  sqlite3_bind_text(st, 1, q->sop, -1, SQLITE_STATIC);
  sqlite3_bind_int64(st, 2, q->size);
  sqlite3_bind_text(st, 3, q->hash, -1, SQLITE_STATIC);
  int rc = sqlite3_step(st);
  sqlite3_reset(st);
  if (rc != SQLITE_DONE) return dberr(x->w, q->msg, sizeof q->msg, "set_file");
  return sqlite3_changes(x->w) == 1 ? 0 : TP_ENOENT;
}

static int do_remove(struct idx_sqlite *x, struct req *q)
{
  sqlite3_int64 series = -1;
  sqlite3_stmt *st = x->s_remove;
  sqlite3_bind_text(st, 1, q->sop, -1, SQLITE_STATIC);
  if (step_pk(st, &series)) return dberr(x->w, q->msg, sizeof q->msg, "remove");
  if (series < 0) return TP_ENOENT;
  mark_study(x, -1);
  st = x->s_dec;
  sqlite3_bind_int64(st, 1, series);
  int rc = sqlite3_step(st);
  sqlite3_reset(st);
  return rc == SQLITE_DONE ? 0 : dberr(x->w, q->msg, sizeof q->msg, "remove");
}

/* Runs a prepared statement that returns no row (transaction control); resets it. */
static int run_ctl(sqlite3 *db, sqlite3_stmt *st, char *err, size_t errlen)
{
  int rc = sqlite3_step(st);
  sqlite3_reset(st);
  if (rc == SQLITE_DONE) return 0;
  if (err && errlen) snprintf(err, errlen, "%s: %s", sqlite3_sql(st), sqlite3_errmsg(db));
  return TP_EDB;
}

static int run_batch(struct idx_sqlite *x, struct req *batch)
{
  char err[256];
  int committed = 0;
  int brc = run_ctl(x->w, x->s_begin, err, sizeof err);
  for (struct req *q = batch; q; q = q->next) {
    if (q->rc) continue;  /* refused before the batch (a failed WAL flush) */
    if (brc) { q->rc = brc; snprintf(q->msg, sizeof q->msg, "%s", err); continue; }
    if (run_ctl(x->w, x->s_savepoint, q->msg, sizeof q->msg)) { q->rc = TP_EDB; continue; }
    switch (q->kind) {
    case REQ_PUT: q->rc = do_put(x, q); break;
    case REQ_SWEEP: q->rc = do_sweep(x, q); break;
    case REQ_SET_FILE: q->rc = do_set_file(x, q); break;
    case REQ_REMOVE: q->rc = do_remove(x, q); break;
    }
    if (q->rc) run_ctl(x->w, x->s_rollback_to, err, sizeof err);
    run_ctl(x->w, x->s_release, err, sizeof err);
  }
  if (!brc) {
    if (run_ctl(x->w, x->s_commit, err, sizeof err)) {
      exec(x->w, "ROLLBACK", NULL, 0);
      for (struct req *q = batch; q; q = q->next)
        if (!q->rc) { q->rc = TP_EDB; snprintf(q->msg, sizeof q->msg, "%s", err); }
      log_error("idx", "commit failed error=\"%s\"", err);
    } else {
      x->commits++;
      committed = 1;
    }
  }
  /* a failed sweep or a rolled-back batch reports no stable series */
  for (struct req *q = batch; q; q = q->next)
    if (q->rc && q->stable) { free(q->stable); q->stable = NULL; q->n_stable = 0; }
  return committed;
}

#define CKPT_PAGES 1000

/* Called by SQLite on the committer thread after each commit (replaces autocheckpoint). */
static int on_wal(void *arg, sqlite3 *db, const char *name, int pages)
{
  (void)db;
  (void)name;
  struct idx_sqlite *x = arg;
  pthread_mutex_lock(&x->mu);
  x->wal_pages = pages;
  if (pages >= CKPT_PAGES) pthread_cond_signal(&x->ckpt_cv);
  pthread_mutex_unlock(&x->mu);
  return SQLITE_OK;
}

static void *checkpointer_main(void *arg)
{
  struct idx_sqlite *x = arg;
  pthread_mutex_lock(&x->mu);
  while (!x->stopping) {
    struct timespec until;
    clock_gettime(CLOCK_REALTIME, &until);
    until.tv_sec += 1;
    if (x->wal_pages < CKPT_PAGES) pthread_cond_timedwait(&x->ckpt_cv, &x->mu, &until);
    if (x->stopping) break;
    if (x->wal_pages == 0) continue;
    pthread_mutex_unlock(&x->mu);
    int log = 0, done = 0;
    int rc = sqlite3_wal_checkpoint_v2(x->c, NULL, SQLITE_CHECKPOINT_PASSIVE, &log, &done);
    if (rc != SQLITE_OK && rc != SQLITE_BUSY)
      log_warn("idx", "checkpoint failed error=\"%s\"", sqlite3_errmsg(x->c));
    pthread_mutex_lock(&x->mu);
    /* everything checkpointed: the writer restarts the WAL at its next commit */
    if (rc == SQLITE_OK && done == log) x->wal_pages = 0;
  }
  pthread_mutex_unlock(&x->mu);
  return NULL;
}

/* A descriptor (a dup, closed by the caller) of the live WAL inode: x->wal_fd is reopened if
 * the path names another inode than it. -1 on error. */
static int wal_fd_live(struct idx_sqlite *x)
{
  struct stat st;
  int fd = -1;
  pthread_mutex_lock(&x->fdmu);
  if (stat(x->wal_path, &st) != 0) goto out;
  if (x->wal_fd < 0 || st.st_dev != x->wal_dev || st.st_ino != x->wal_ino) {
    if (x->wal_fd >= 0) close(x->wal_fd);
    x->wal_fd = open(x->wal_path, O_RDONLY | O_CLOEXEC);
    if (x->wal_fd < 0) goto out;
    if (fstat(x->wal_fd, &st) != 0) { close(x->wal_fd); x->wal_fd = -1; goto out; }
    x->wal_dev = st.st_dev;
    x->wal_ino = st.st_ino;
  }
  fd = fcntl(x->wal_fd, F_DUPFD_CLOEXEC, 0);
out:
  pthread_mutex_unlock(&x->fdmu);
  return fd;
}

static void *syncer_main(void *arg)
{
  struct idx_sqlite *x = arg;
  pthread_setname_np(pthread_self(), "tp-walsync");  /* for top -H, and the fault-injection test */
  pthread_mutex_lock(&x->mu);
  for (;;) {
    /* idle while a flush that covers the newest commit has started already */
    while (x->flush_from >= x->committed && !x->stopping && !x->sync_err) pthread_cond_wait(&x->sync_cv, &x->mu);
    if (x->sync_err || (x->flush_from >= x->committed && x->stopping)) break;
    uint64_t upto = x->committed;  /* every frame of commits <= upto is written already */
    x->flush_from = upto;
    int (*hook)(void *, int) = x->sync_hook;
    void *harg = x->sync_hook_arg;
    pthread_mutex_unlock(&x->mu);
    int fd = wal_fd_live(x), rc = TP_EIO;
    if (fd >= 0) {
      rc = hook ? hook(harg, fd) : (fdatasync(fd) == 0 ? 0 : TP_EIO);
      close(fd);
    }
    if (rc) log_error("idx", "WAL flush failed path=%s error=\"%s\" errno=\"%s\"", x->wal_path, tp_strerror(rc), strerror(errno));
    pthread_mutex_lock(&x->mu);
    x->wal_syncs++;
    if (rc) x->sync_err = rc;
    else if (upto > x->synced) x->synced = upto;  /* flushes may end out of order */
    pthread_cond_broadcast(&x->synced_cv);
  }
  pthread_mutex_unlock(&x->mu);
  return NULL;
}

static void *committer_main(void *arg)
{
  struct idx_sqlite *x = arg;
  pthread_mutex_lock(&x->mu);
  for (;;) {
    while (!x->head && !x->stopping) pthread_cond_wait(&x->work_cv, &x->mu);
    if (!x->head && x->stopping) break;
    struct req *batch = x->head;
    x->head = x->tail = NULL;
    uint64_t seq = 0;
    int failed = x->sync_err != 0;
    if (failed) {
      /* a WAL flush failed: nothing more is acknowledged (see DESIGN). Removals still run,
       * unflushed: they take back rows of instances that were refused (whose files go), and
       * if one is lost, start-up recovery removes a row without its file anyway */
      for (struct req *q = batch; q; q = q->next)
        if (q->kind != REQ_REMOVE) {
          q->rc = TP_EIO;
          snprintf(q->msg, sizeof q->msg, "an index WAL flush failed: " STOPPED);
        }
    }
    pthread_mutex_unlock(&x->mu);
    int committed = run_batch(x, batch);
    if (committed) __atomic_add_fetch(&x->generation, 1, __ATOMIC_RELEASE);  /* after the data is visible */
    pthread_mutex_lock(&x->mu);
    if (committed && !failed) {
      seq = ++x->committed;
      pthread_cond_signal(&x->sync_cv);
    }
    for (struct req *q = batch, *nx; q; q = nx) {
      nx = q->next;  /* q belongs to its waiter once done is set */
      q->seq = q->rc ? 0 : seq;
      q->done = 1;
      pthread_cond_signal(&q->cv);
    }
  }
  pthread_mutex_unlock(&x->mu);
  return NULL;
}

/* Queues q, runs overlap(arg) (if any) while the committer works, then waits for q. */
static int submit_overlap(struct idx_sqlite *x, struct req *q, int (*overlap)(void *), void *arg, int *orc)
{
  pthread_cond_init(&q->cv, NULL);
  pthread_mutex_lock(&x->mu);
  if (x->stopping) {
    pthread_mutex_unlock(&x->mu);
    pthread_cond_destroy(&q->cv);
    return TP_ECANCELED;
  }
  q->next = NULL;
  if (x->tail) x->tail->next = q; else x->head = q;
  x->tail = q;
  pthread_cond_signal(&x->work_cv);
  if (overlap) {
    pthread_mutex_unlock(&x->mu);
    int r = overlap(arg);
    if (orc) *orc = r;
    pthread_mutex_lock(&x->mu);
  }
  while (!q->done) pthread_cond_wait(&q->cv, &x->mu);
  /* committed; answered when its WAL frames are flushed too */
  while (q->seq && x->synced < q->seq && !x->sync_err) pthread_cond_wait(&x->synced_cv, &x->mu);
  if (q->seq && x->synced < q->seq) {
    q->rc = TP_EUNFLUSHED;
    snprintf(q->msg, sizeof q->msg, "committed, but the index WAL flush failed: " STOPPED);
  }
  pthread_mutex_unlock(&x->mu);
  pthread_cond_destroy(&q->cv);
  return q->rc;
}

static int submit(struct idx_sqlite *x, struct req *q) { return submit_overlap(x, q, NULL, NULL, NULL); }

static int sq_put(struct idx *ix, const struct idx_instance *in, enum idx_put_mode mode, int (*overlap)(void *),
                  void *arg, int *overlap_rc, char *err, size_t errlen)
{
  struct req q;
  memset(&q, 0, sizeof q);
  q.kind = REQ_PUT;
  q.in = in;
  q.mode = mode;
  int rc = submit_overlap((struct idx_sqlite *)ix, &q, overlap, arg, overlap_rc);
  if (rc && err && errlen) snprintf(err, errlen, "%s", q.msg[0] ? q.msg : tp_strerror(rc));
  return rc;
}

static int sq_sweep(struct idx *ix, double now, double age, struct idx_stable **out, size_t *n)
{
  struct req q;
  memset(&q, 0, sizeof q);
  q.kind = REQ_SWEEP;
  q.now = now;
  q.age = age;
  int rc = submit((struct idx_sqlite *)ix, &q);
  *out = q.stable;
  *n = q.n_stable;
  return rc;
}

static int sq_set_file(struct idx *ix, const char *sop_uid, int64_t size, const char *hash)
{
  struct req q;
  memset(&q, 0, sizeof q);
  q.kind = REQ_SET_FILE;
  q.sop = sop_uid;
  q.size = size;
  q.hash = hash;
  return submit((struct idx_sqlite *)ix, &q);
}

static int sq_remove(struct idx *ix, const char *sop_uid)
{
  struct req q;
  memset(&q, 0, sizeof q);
  q.kind = REQ_REMOVE;
  q.sop = sop_uid;
  return submit((struct idx_sqlite *)ix, &q);
}

static int sq_newest(struct idx *ix, double *t)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  pthread_mutex_lock(&x->rmu);
  sqlite3_stmt *st = x->s_newest;
  int rc = sqlite3_step(st), ret = TP_EDB;
  if (rc == SQLITE_ROW) {
    if (sqlite3_column_type(st, 0) == SQLITE_NULL) ret = TP_ENOENT;
    else { *t = sqlite3_column_double(st, 0); ret = 0; }
  }
  sqlite3_reset(st);
  pthread_mutex_unlock(&x->rmu);
  return ret;
}

/* Rows are copied out first, so that the callback may write (through the committer). */
static int sq_each_since(struct idx *ix, double since, long limit, idx_row_cb cb, void *arg)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  struct item { char sop[65], hash[65], path[512]; int64_t size; double t; } *v = NULL;
  size_t n = 0, cap = 0;
  int ret = 0, rc;
  pthread_mutex_lock(&x->rmu);
  sqlite3_stmt *st = x->s_since;
  sqlite3_bind_double(st, 1, since);
  sqlite3_bind_int64(st, 2, limit);
  while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
    if (n == cap) {
      size_t nc = cap ? cap * 2 : 256;
      struct item *p = realloc(v, nc * sizeof *p);
      if (!p) { ret = TP_ENOMEM; break; }
      v = p;
      cap = nc;
    }
    struct item *e = &v[n++];
    snprintf(e->sop, sizeof e->sop, "%s", (const char *)sqlite3_column_text(st, 0));
    snprintf(e->path, sizeof e->path, "%s", (const char *)sqlite3_column_text(st, 1));
    e->size = sqlite3_column_int64(st, 2);
    snprintf(e->hash, sizeof e->hash, "%s", (const char *)sqlite3_column_text(st, 3));
    e->t = sqlite3_column_double(st, 4);
  }
  if (!ret && rc != SQLITE_DONE) ret = TP_EDB;
  sqlite3_reset(st);
  pthread_mutex_unlock(&x->rmu);
  for (size_t i = 0; i < n && !ret; i++) {
    struct idx_row r = {v[i].sop, v[i].path, v[i].hash, v[i].size, v[i].t};
    ret = cb(arg, &r);
  }
  free(v);
  return ret;
}

static int sq_find(struct idx *ix, const char *sop_uid, struct idx_found *out)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  pthread_mutex_lock(&x->rmu);
  sqlite3_stmt *st = x->s_find;
  sqlite3_bind_text(st, 1, sop_uid, -1, SQLITE_TRANSIENT);
  int rc = sqlite3_step(st), ret;
  if (rc == SQLITE_ROW) {
    snprintf(out->hash, sizeof out->hash, "%s", (const char *)sqlite3_column_text(st, 0));
    snprintf(out->path, sizeof out->path, "%s", (const char *)sqlite3_column_text(st, 1));
    snprintf(out->series_uid, sizeof out->series_uid, "%s", (const char *)sqlite3_column_text(st, 2));
    ret = 0;
  } else {
    ret = rc == SQLITE_DONE ? TP_ENOENT : TP_EDB;
  }
  sqlite3_reset(st);
  pthread_mutex_unlock(&x->rmu);
  return ret;
}

static int sq_counts(struct idx *ix, struct idx_counts *out)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  pthread_mutex_lock(&x->rmu);
  sqlite3_stmt *st = x->s_counts;
  int rc = sqlite3_step(st), ret = TP_EDB;
  if (rc == SQLITE_ROW) {
    out->patients = sqlite3_column_int64(st, 0);
    out->studies = sqlite3_column_int64(st, 1);
    out->series = sqlite3_column_int64(st, 2);
    out->instances = sqlite3_column_int64(st, 3);
    ret = 0;
  }
  sqlite3_reset(st);
  pthread_mutex_unlock(&x->rmu);
  return ret;
}

static int sq_series_get(struct idx *ix, const char *series_uid, struct idx_series *out)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  pthread_mutex_lock(&x->rmu);
  sqlite3_stmt *st = x->s_series_get;
  sqlite3_bind_text(st, 1, series_uid, -1, SQLITE_TRANSIENT);
  int rc = sqlite3_step(st), ret;
  if (rc == SQLITE_ROW) {
    memset(out, 0, sizeof *out);
    snprintf(out->series_uid, sizeof out->series_uid, "%s", (const char *)sqlite3_column_text(st, 0));
    snprintf(out->study_uid, sizeof out->study_uid, "%s", (const char *)sqlite3_column_text(st, 1));
    snprintf(out->modality, sizeof out->modality, "%s", (const char *)sqlite3_column_text(st, 2));
    out->stable = strcmp((const char *)sqlite3_column_text(st, 3), "stable") == 0;
    out->last_instance_at = sqlite3_column_double(st, 4);
    out->instances = sqlite3_column_int64(st, 5);
    snprintf(out->description, sizeof out->description, "%s", col_text(st, 6));
    out->has_number = sqlite3_column_type(st, 7) != SQLITE_NULL;
    out->number = (long)sqlite3_column_int64(st, 7);
    snprintf(out->urgency, sizeof out->urgency, "%s", col_text(st, 8));
    out->wanted_at = sqlite3_column_double(st, 9);
    ret = 0;
  } else {
    ret = rc == SQLITE_DONE ? TP_ENOENT : TP_EDB;
  }
  sqlite3_reset(st);
  pthread_mutex_unlock(&x->rmu);
  return ret;
}

/* Paths are copied out first (as in sq_each_since), so that the callback may use the index. */
static int sq_series_files(struct idx *ix, const char *series_uid, int (*cb)(void *, const char *), void *arg)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  char **v = NULL;
  size_t n = 0, cap = 0;
  int ret = 0, rc;
  pthread_mutex_lock(&x->rmu);
  sqlite3_stmt *st = x->s_series_files;
  sqlite3_bind_text(st, 1, series_uid, -1, SQLITE_TRANSIENT);
  while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
    if (n == cap) {
      size_t nc = cap ? cap * 2 : 256;
      char **p = realloc(v, nc * sizeof *p);
      if (!p) { ret = TP_ENOMEM; break; }
      v = p;
      cap = nc;
    }
    if (!(v[n] = strdup((const char *)sqlite3_column_text(st, 0)))) { ret = TP_ENOMEM; break; }
    n++;
  }
  if (!ret && rc != SQLITE_DONE) ret = TP_EDB;
  sqlite3_reset(st);
  pthread_mutex_unlock(&x->rmu);
  for (size_t i = 0; i < n && !ret; i++) ret = cb(arg, v[i]);
  for (size_t i = 0; i < n; i++) free(v[i]);
  free(v);
  return ret;
}

/* ---- the read-only queries of the REST API ----
 * They run on a pool of NREADERS reader connections (not on x->r, whose mutex the ingest
 * path's lookups take): each connection has its own mutex and its own prepared statements,
 * made at first use and kept. A thread takes the connection it was given at its first query
 * (round robin, a thread-local hint), another idle one if that is busy, and waits for its own
 * only when all are busy: libmicrohttpd's pool threads (4) each end up with a connection of
 * their own, and no connection is ever used by two threads at once (SQLITE_OPEN_NOMUTEX). In
 * WAL mode a reader never waits for the writer. The study list's SQL is assembled from fixed
 * fragments, one statement per combination of filters present (FILTERS bits), so that each
 * combination gets its own plan (an index on the one filtered column, not a scan with
 * "?1 IS NULL OR ..."); user values are only ever bound.
 * A study's series aggregates (series, instances, modalities) cost a walk of its series; the
 * list's page query does not do it: each connection keeps the aggregates it computed (AGG_SLOTS,
 * by study pk) with the generation read before computing them, and the committer marks a study
 * (touched[], before the commit) with the generation its commit makes. An entry serves while
 * its generation is at least the study's mark (and all_touched): a write to the study makes
 * the next list compute it again, a write elsewhere does not. Marks that share a slot only
 * cause a recomputation. */

enum { F_PID = 1, F_PNAME = 2, F_ACC = 4, F_MOD = 8, F_DATE = 16, FILTERS = 32 };
enum { RQ_STUDY_GET, RQ_STUDY_PK, RQ_STUDY_SERIES, RQ_SERIES_PK, RQ_SERIES_COUNT, RQ_SERIES_INST, RQ_INST_GET,
       RQ_STUDY_AGG, NRQ };

/* The series aggregates of a study in one subquery ("series|instances|CT,MR": one walk of the
 * study's series_study range instead of three), split by study_row. */
static const char SQL_STUDY_COLS[] =
  "SELECT t.study_uid, p.patient_id, p.patient_name, t.study_date, t.study_description, t.accession_number, "
  "(SELECT count(*) || '|' || coalesce(sum(instance_count), 0) || '|' || "
  "coalesce(group_concat(DISTINCT nullif(modality, '')), '') FROM series WHERE study_pk = t.pk) "
  "FROM studies t JOIN patients p ON p.pk = t.patient_pk ";
/* The list's page: the study's own columns and its pk (the aggregates come from struct agg). */
static const char SQL_PAGE_COLS[] =
  "SELECT t.study_uid, p.patient_id, p.patient_name, t.study_date, t.study_description, t.accession_number, "
  "t.pk FROM studies t JOIN patients p ON p.pk = t.patient_pk ";
#define SERIES_COLS \
  "SELECT s.series_uid, ?2, s.modality, s.state, s.last_instance_at, s.instance_count, s.series_description, " \
  "s.series_number FROM series s "
#define INST_COLS \
  "SELECT i.sop_uid, i.instance_number, i.image_position, i.pixel_spacing, i.image_orientation, i.rows, " \
  "i.columns, i.size, i.hash, i.received_at, i.path, ?2 FROM instances i "
static const char *const rq_sql[NRQ] = {
  [RQ_STUDY_GET] = NULL,  /* SQL_STUDY_COLS + "WHERE t.study_uid = ?1" (assembled at prepare) */
  [RQ_STUDY_PK] = "SELECT pk FROM studies WHERE study_uid = ?1",
  [RQ_STUDY_SERIES] = SERIES_COLS "WHERE s.study_pk = ?1 "
                      "ORDER BY s.series_number IS NULL, s.series_number, s.series_uid",
  [RQ_SERIES_PK] = "SELECT pk FROM series WHERE series_uid = ?1",
  [RQ_SERIES_COUNT] = "SELECT count(*) FROM instances WHERE series_pk = ?1",
  [RQ_SERIES_INST] = INST_COLS "WHERE i.series_pk = ?1 "
                     "ORDER BY i.instance_number IS NULL, i.instance_number, i.sop_uid LIMIT ?3 OFFSET ?4",
  [RQ_INST_GET] = "SELECT i.sop_uid, i.instance_number, i.image_position, i.pixel_spacing, i.image_orientation, "
                  "i.rows, i.columns, i.size, i.hash, i.received_at, i.path, s.series_uid "
                  "FROM instances i JOIN series s ON s.pk = i.series_pk WHERE i.sop_uid = ?1",
  [RQ_STUDY_AGG] = "SELECT count(*) || '|' || coalesce(sum(instance_count), 0) || '|' || "
                   "coalesce(group_concat(DISTINCT nullif(modality, '')), '') FROM series WHERE study_pk = ?1",
};

/* A study's series aggregates as a connection computed them. */
struct agg {
  int64_t pk;                  /* 0: empty slot */
  uint64_t gen;                /* the index's generation read before computing them */
  int64_t n_series, n_instances;
  char modalities[128];
};

struct rconn {
  pthread_mutex_t mu;
  sqlite3 *db;
  sqlite3_stmt *rq[NRQ];
  sqlite3_stmt *list[FILTERS], *count[FILTERS];   /* the study list and its count, per filter set */
  struct agg *aggs;                               /* AGG_SLOTS, allocated at first use */
};

static _Thread_local int reader_hint = -1;

static struct rconn *reader_take(struct idx_sqlite *x)
{
  if (reader_hint < 0)
    reader_hint = (int)(__atomic_fetch_add(&x->next_reader, 1u, __ATOMIC_RELAXED) % NREADERS);
  for (int k = 0; k < NREADERS; k++) {
    struct rconn *c = &x->readers[(reader_hint + k) % NREADERS];
    if (pthread_mutex_trylock(&c->mu) == 0) return c;
  }
  struct rconn *c = &x->readers[reader_hint];
  pthread_mutex_lock(&c->mu);
  return c;
}

static void reader_give(struct rconn *c) { pthread_mutex_unlock(&c->mu); }

static int prep(sqlite3 *db, const char *sql, sqlite3_stmt **st)
{
  if (*st) return 0;
  return sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT, st, NULL) == SQLITE_OK ? 0 : TP_EDB;
}

static int rq(struct rconn *c, int which, sqlite3_stmt **out)
{
  if (!c->rq[which]) {
    char sql[1024];
    const char *text = rq_sql[which];
    if (which == RQ_STUDY_GET) {
      snprintf(sql, sizeof sql, "%sWHERE t.study_uid = ?1", SQL_STUDY_COLS);
      text = sql;
    }
    if (prep(c->db, text, &c->rq[which])) {
      log_error("idx", "prepare failed: %s", sqlite3_errmsg(c->db));
      return TP_EDB;
    }
  }
  *out = c->rq[which];
  return 0;
}

/* The WHERE clause of a study query with the filters of mask (fixed text; values bound as ?1..?6). */
static void study_where(int mask, char *buf, size_t n)
{
  snprintf(buf, n, "WHERE 1%s%s%s%s%s ", (mask & F_PID) ? " AND p.patient_id GLOB ?1" : "",
           (mask & F_PNAME) ? " AND p.patient_name LIKE ?2 ESCAPE '\\'" : "",
           (mask & F_ACC) ? " AND t.accession_number GLOB ?3" : "",
           (mask & F_MOD) ? " AND EXISTS (SELECT 1 FROM series s WHERE s.study_pk = t.pk AND s.modality GLOB ?4)" : "",
           (mask & F_DATE) ? " AND t.study_date >= ?5 AND t.study_date <= ?6" : "");
}

static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

/* "MR,CT" (distinct, in no order) as "CT\MR" into out. */
static void modalities_sorted(const char *s, char *out, size_t n)
{
  char buf[128], *v[32];
  int k = 0;
  snprintf(buf, sizeof buf, "%s", s);
  for (char *save = NULL, *t = strtok_r(buf, ",", &save); t && k < 32; t = strtok_r(NULL, ",", &save)) v[k++] = t;
  qsort(v, (size_t)k, sizeof v[0], cmp_str);
  size_t len = 0;
  out[0] = 0;
  for (int i = 0; i < k; i++) {
    int w = snprintf(out + len, n - len, "%s%s", i ? "\\" : "", v[i]);
    if (w < 0 || (size_t)w >= n - len) break;
    len += (size_t)w;
  }
}

/* A text column into buf (n bytes), cut to fit: the study list copies 600 of them per page, where
 * snprintf's format parsing showed in profiles. */
static void col_copy(sqlite3_stmt *st, int i, char *buf, size_t n)
{
  const unsigned char *t = sqlite3_column_text(st, i);
  size_t len = t ? (size_t)sqlite3_column_bytes(st, i) : 0;
  if (len >= n) len = n - 1;
  if (len) memcpy(buf, t, len);
  buf[len] = 0;
}

/* "series|instances|MR,CT" (RQ_STUDY_AGG's text) into its parts, the modalities sorted. */
static void agg_parse(const char *s, int64_t *n_series, int64_t *n_instances, char *mods, size_t n)
{
  char *end;
  *n_series = strtoll(s, &end, 10);
  *n_instances = 0;
  mods[0] = 0;
  if (*end == '|') *n_instances = strtoll(end + 1, &end, 10);
  if (*end == '|') modalities_sorted(end + 1, mods, n);
}

static void study_row(sqlite3_stmt *st, struct idx_study *o)
{
  col_copy(st, 0, o->study_uid, sizeof o->study_uid);
  col_copy(st, 1, o->patient_id, sizeof o->patient_id);
  col_copy(st, 2, o->patient_name, sizeof o->patient_name);
  col_copy(st, 3, o->study_date, sizeof o->study_date);
  col_copy(st, 4, o->study_description, sizeof o->study_description);
  col_copy(st, 5, o->accession_number, sizeof o->accession_number);
  agg_parse(col_text(st, 6), &o->n_series, &o->n_instances, o->modalities, sizeof o->modalities);
}

/* The study's aggregates for the list: this connection's entry if no write touched the study
 * since it was computed, else computed now (RQ_STUDY_AGG) under gen, read before. */
static int study_agg(struct idx_sqlite *x, struct rconn *c, sqlite3_int64 pk, uint64_t gen, struct idx_study *o)
{
  if (!c->aggs && !(c->aggs = calloc(AGG_SLOTS, sizeof *c->aggs))) return TP_ENOMEM;
  struct agg *a = &c->aggs[(uint64_t)pk % AGG_SLOTS];
  uint64_t mark = __atomic_load_n(&x->touched[(uint64_t)pk % STUDY_SLOTS], __ATOMIC_ACQUIRE);
  uint64_t all = __atomic_load_n(&x->all_touched, __ATOMIC_ACQUIRE);
  if (a->pk != pk || a->gen < mark || a->gen < all) {
    sqlite3_stmt *st;
    int ret = rq(c, RQ_STUDY_AGG, &st);
    if (ret) return ret;
    sqlite3_bind_int64(st, 1, pk);
    int rc = sqlite3_step(st);
    if (rc != SQLITE_ROW) {
      sqlite3_reset(st);
      return dberr(c->db, NULL, 0, "study aggregates");
    }
    a->pk = pk;
    a->gen = gen;
    agg_parse(col_text(st, 0), &a->n_series, &a->n_instances, a->modalities, sizeof a->modalities);
    sqlite3_reset(st);
  }
  o->n_series = a->n_series;
  o->n_instances = a->n_instances;
  memcpy(o->modalities, a->modalities, sizeof o->modalities);
  return 0;
}

static void bind_query(sqlite3_stmt *st, const struct idx_study_query *q)
{
  if (q->patient_id_glob) sqlite3_bind_text(st, 1, q->patient_id_glob, -1, SQLITE_STATIC);
  if (q->patient_name_like) sqlite3_bind_text(st, 2, q->patient_name_like, -1, SQLITE_STATIC);
  if (q->accession_glob) sqlite3_bind_text(st, 3, q->accession_glob, -1, SQLITE_STATIC);
  if (q->modality_glob) sqlite3_bind_text(st, 4, q->modality_glob, -1, SQLITE_STATIC);
  if (q->date_from || q->date_to) {
    /* an open start still excludes studies without a date (''), an open end takes every date */
    sqlite3_bind_text(st, 5, q->date_from ? q->date_from : "0", -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 6, q->date_to ? q->date_to : "99999999", -1, SQLITE_STATIC);
  }
}

static int sq_query_studies(struct idx *ix, const struct idx_study_query *q, idx_study_cb cb, void *arg,
                            int64_t *total)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  int mask = (q->patient_id_glob ? F_PID : 0) | (q->patient_name_like ? F_PNAME : 0) |
             (q->accession_glob ? F_ACC : 0) | (q->modality_glob ? F_MOD : 0) |
             (q->date_from || q->date_to ? F_DATE : 0);
  struct rconn *c = reader_take(x);
  int ret = 0, rc;
  char where[512], sql[2048];
  if (!c->list[mask]) {
    study_where(mask, where, sizeof where);
    snprintf(sql, sizeof sql, "%s%sORDER BY t.study_date DESC, t.pk DESC LIMIT ?7 OFFSET ?8", SQL_PAGE_COLS, where);
    if (prep(c->db, sql, &c->list[mask])) { ret = dberr(c->db, NULL, 0, "prepare"); goto done; }
  }
  if (total && !c->count[mask]) {
    study_where(mask, where, sizeof where);
    /* without a patient filter the join is not needed (every study has its patient) */
    snprintf(sql, sizeof sql, "SELECT count(*) FROM studies t %s%s",
             (mask & (F_PID | F_PNAME)) ? "JOIN patients p ON p.pk = t.patient_pk " : "", where);
    if (prep(c->db, sql, &c->count[mask])) { ret = dberr(c->db, NULL, 0, "prepare"); goto done; }
  }
  sqlite3_stmt *st = c->list[mask];
  bind_query(st, q);
  sqlite3_bind_int64(st, 7, q->limit);
  sqlite3_bind_int64(st, 8, q->offset);
  struct idx_study row;
  uint64_t gen = __atomic_load_n(&x->generation, __ATOMIC_ACQUIRE);
  while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
    col_copy(st, 0, row.study_uid, sizeof row.study_uid);
    col_copy(st, 1, row.patient_id, sizeof row.patient_id);
    col_copy(st, 2, row.patient_name, sizeof row.patient_name);
    col_copy(st, 3, row.study_date, sizeof row.study_date);
    col_copy(st, 4, row.study_description, sizeof row.study_description);
    col_copy(st, 5, row.accession_number, sizeof row.accession_number);
    if ((ret = study_agg(x, c, sqlite3_column_int64(st, 6), gen, &row)) != 0) break;
    if ((ret = cb(arg, &row)) != 0) break;
  }
  if (!ret && rc != SQLITE_DONE) ret = dberr(c->db, NULL, 0, "study list");
  sqlite3_reset(st);
  sqlite3_clear_bindings(st);
  if (!ret && total) {
    st = c->count[mask];
    bind_query(st, q);
    if (sqlite3_step(st) == SQLITE_ROW) *total = sqlite3_column_int64(st, 0);
    else ret = dberr(c->db, NULL, 0, "study count");
    sqlite3_reset(st);
    sqlite3_clear_bindings(st);
  }
done:
  reader_give(c);
  return ret;
}

static int sq_study_get(struct idx *ix, const char *study_uid, struct idx_study *out)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  struct rconn *c = reader_take(x);
  sqlite3_stmt *st;
  int ret = rq(c, RQ_STUDY_GET, &st);
  if (!ret) {
    sqlite3_bind_text(st, 1, study_uid, -1, SQLITE_STATIC);
    int rc = sqlite3_step(st);
    if (rc == SQLITE_ROW) study_row(st, out);
    else ret = rc == SQLITE_DONE ? TP_ENOENT : dberr(c->db, NULL, 0, "study");
    sqlite3_reset(st);
  }
  reader_give(c);
  return ret;
}

/* The pk of a UID through one of the *_PK statements: 0, TP_ENOENT or TP_EDB. */
static int pk_of(struct rconn *c, int which, const char *uid, sqlite3_int64 *pk)
{
  sqlite3_stmt *st;
  int ret = rq(c, which, &st);
  if (ret) return ret;
  sqlite3_bind_text(st, 1, uid, -1, SQLITE_STATIC);
  return find_pk(st, pk);
}

static int sq_study_series(struct idx *ix, const char *study_uid, idx_series_cb cb, void *arg)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  struct rconn *c = reader_take(x);
  sqlite3_int64 pk;
  sqlite3_stmt *st;
  int ret = pk_of(c, RQ_STUDY_PK, study_uid, &pk), rc;
  if (!ret) ret = rq(c, RQ_STUDY_SERIES, &st);
  if (!ret) {
    sqlite3_bind_int64(st, 1, pk);
    sqlite3_bind_text(st, 2, study_uid, -1, SQLITE_STATIC);
    struct idx_series s;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
      memset(&s, 0, sizeof s);
      snprintf(s.series_uid, sizeof s.series_uid, "%s", col_text(st, 0));
      snprintf(s.study_uid, sizeof s.study_uid, "%s", col_text(st, 1));
      snprintf(s.modality, sizeof s.modality, "%s", col_text(st, 2));
      s.stable = strcmp(col_text(st, 3), "stable") == 0;
      s.last_instance_at = sqlite3_column_double(st, 4);
      s.instances = sqlite3_column_int64(st, 5);
      snprintf(s.description, sizeof s.description, "%s", col_text(st, 6));
      s.has_number = sqlite3_column_type(st, 7) != SQLITE_NULL;
      s.number = (long)sqlite3_column_int64(st, 7);
      if ((ret = cb(arg, &s)) != 0) break;
    }
    if (!ret && rc != SQLITE_DONE) ret = dberr(c->db, NULL, 0, "series of study");
    sqlite3_reset(st);
  }
  reader_give(c);
  return ret;
}

static void inst_row(sqlite3_stmt *st, struct idx_inst *o)
{
  memset(o, 0, sizeof *o);
  snprintf(o->sop_uid, sizeof o->sop_uid, "%s", col_text(st, 0));
  o->has_instance_number = sqlite3_column_type(st, 1) != SQLITE_NULL;
  o->instance_number = (long)sqlite3_column_int64(st, 1);
  snprintf(o->image_position, sizeof o->image_position, "%s", col_text(st, 2));
  snprintf(o->pixel_spacing, sizeof o->pixel_spacing, "%s", col_text(st, 3));
  snprintf(o->image_orientation, sizeof o->image_orientation, "%s", col_text(st, 4));
  o->rows = (long)sqlite3_column_int64(st, 5);
  o->columns = (long)sqlite3_column_int64(st, 6);
  o->size = sqlite3_column_int64(st, 7);
  snprintf(o->hash, sizeof o->hash, "%s", col_text(st, 8));
  o->received_at = sqlite3_column_double(st, 9);
  snprintf(o->path, sizeof o->path, "%s", col_text(st, 10));
  snprintf(o->series_uid, sizeof o->series_uid, "%s", col_text(st, 11));
}

static int sq_series_instances(struct idx *ix, const char *series_uid, long limit, long offset, idx_inst_cb cb,
                               void *arg, int64_t *total)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  struct rconn *c = reader_take(x);
  sqlite3_int64 pk;
  sqlite3_stmt *st;
  int ret = pk_of(c, RQ_SERIES_PK, series_uid, &pk), rc;
  if (!ret && total && !(ret = rq(c, RQ_SERIES_COUNT, &st))) {
    sqlite3_bind_int64(st, 1, pk);
    if (sqlite3_step(st) == SQLITE_ROW) *total = sqlite3_column_int64(st, 0);
    else ret = dberr(c->db, NULL, 0, "instance count");
    sqlite3_reset(st);
  }
  if (!ret) ret = rq(c, RQ_SERIES_INST, &st);
  if (!ret) {
    sqlite3_bind_int64(st, 1, pk);
    sqlite3_bind_text(st, 2, series_uid, -1, SQLITE_STATIC);
    sqlite3_bind_int64(st, 3, limit < 0 ? -1 : limit);
    sqlite3_bind_int64(st, 4, offset < 0 ? 0 : offset);
    struct idx_inst *row = malloc(sizeof *row);
    if (!row) ret = TP_ENOMEM;
    while (row && (rc = sqlite3_step(st)) == SQLITE_ROW) {
      inst_row(st, row);
      if ((ret = cb(arg, row)) != 0) break;
    }
    if (row && !ret && rc != SQLITE_DONE) ret = dberr(c->db, NULL, 0, "instances of series");
    free(row);
    sqlite3_reset(st);
  }
  reader_give(c);
  return ret;
}

static int sq_instance_get(struct idx *ix, const char *sop_uid, struct idx_inst *out)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  struct rconn *c = reader_take(x);
  sqlite3_stmt *st;
  int ret = rq(c, RQ_INST_GET, &st);
  if (!ret) {
    sqlite3_bind_text(st, 1, sop_uid, -1, SQLITE_STATIC);
    int rc = sqlite3_step(st);
    if (rc == SQLITE_ROW) inst_row(st, out);
    else ret = rc == SQLITE_DONE ? TP_ENOENT : dberr(c->db, NULL, 0, "instance");
    sqlite3_reset(st);
  }
  reader_give(c);
  return ret;
}

static int sq_generation(struct idx *ix, uint64_t *out)
{
  *out = __atomic_load_n(&((struct idx_sqlite *)ix)->generation, __ATOMIC_ACQUIRE);
  return 0;
}

static void readers_close(struct idx_sqlite *x)
{
  for (int i = 0; i < NREADERS; i++) {
    struct rconn *c = &x->readers[i];
    for (int k = 0; k < NRQ; k++) sqlite3_finalize(c->rq[k]);
    for (int k = 0; k < FILTERS; k++) {
      sqlite3_finalize(c->list[k]);
      sqlite3_finalize(c->count[k]);
    }
    free(c->aggs);
    sqlite3_close(c->db);
    pthread_mutex_destroy(&c->mu);
    memset(c, 0, sizeof *c);
  }
}

static void finalize_all(struct idx_sqlite *x)
{
  sqlite3_stmt **all[] = {&x->s_patient_pk, &x->s_study_pk, &x->s_patient, &x->s_study, &x->s_series, &x->s_insert, &x->s_replace,
                          &x->s_sweep, &x->s_find, &x->s_counts, &x->s_setfile, &x->s_newest,
                          &x->s_since, &x->s_remove, &x->s_dec, &x->s_series_get, &x->s_series_files, &x->s_begin, &x->s_commit,
                          &x->s_savepoint, &x->s_release, &x->s_rollback_to};
  for (size_t i = 0; i < sizeof all / sizeof all[0]; i++) {
    sqlite3_finalize(*all[i]);
    *all[i] = NULL;
  }
}

static void sq_close(struct idx *ix)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  if (x->started) {
    pthread_mutex_lock(&x->mu);
    x->stopping = 1;
    pthread_cond_broadcast(&x->work_cv);
    pthread_mutex_unlock(&x->mu);
    pthread_join(x->committer, NULL);
  }
  if (x->n_syncers) {
    /* after the committer: the last commits are flushed before they stop */
    pthread_mutex_lock(&x->mu);
    x->stopping = 1;
    pthread_cond_broadcast(&x->sync_cv);
    pthread_mutex_unlock(&x->mu);
    for (int i = 0; i < x->n_syncers; i++) pthread_join(x->syncer[i], NULL);
  }
  if (x->wal_fd >= 0) close(x->wal_fd);
  if (x->started) log_info("idx", "closed commits=%ld wal_syncs=%ld", x->commits, x->wal_syncs);
  if (x->ckpt_started) {
    pthread_mutex_lock(&x->mu);
    x->stopping = 1;
    pthread_cond_broadcast(&x->ckpt_cv);
    pthread_mutex_unlock(&x->mu);
    pthread_join(x->checkpointer, NULL);
  }
  sqlite3_close(x->c);
  if (x->readers) readers_close(x);
  free(x->readers);
  free(x->touched);
  finalize_all(x);
  if (x->w) {
    /* fold the WAL back into the database so that a clean stop leaves one file */
    sqlite3_exec(x->w, "PRAGMA wal_checkpoint(TRUNCATE)", NULL, NULL, NULL);
  }
  sqlite3_close(x->r);
  sqlite3_close(x->w);
  pthread_mutex_destroy(&x->rmu);
  pthread_mutex_destroy(&x->mu);
  pthread_cond_destroy(&x->work_cv);
  pthread_cond_destroy(&x->ckpt_cv);
  pthread_cond_destroy(&x->sync_cv);
  pthread_cond_destroy(&x->synced_cv);
  pthread_mutex_destroy(&x->fdmu);
  free(x);
}

static int sq_schema_from(struct idx *ix) { return ((struct idx_sqlite *)ix)->from_version; }

static int sq_status(struct idx *ix, char *msg, size_t msglen)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  pthread_mutex_lock(&x->mu);
  int rc = x->sync_err;
  pthread_mutex_unlock(&x->mu);
  if (rc && msg && msglen)
    snprintf(msg, msglen, "a flush of %s failed: " STOPPED, x->wal_path);
  return rc;
}

static const struct idx_ops sqlite_ops = {
  .name = "sqlite",
  .put = sq_put,
  .find = sq_find,
  .counts = sq_counts,
  .sweep = sq_sweep,
  .newest = sq_newest,
  .each_since = sq_each_since,
  .set_file = sq_set_file,
  .schema_from = sq_schema_from,
  .status = sq_status,
  .remove = sq_remove,
  .series_get = sq_series_get,
  .series_files = sq_series_files,
  .query_studies = sq_query_studies,
  .study_get = sq_study_get,
  .study_series = sq_study_series,
  .series_instances = sq_series_instances,
  .instance_get = sq_instance_get,
  .generation = sq_generation,
  .close = sq_close,
};

/* Columns added to existing tables: schema.sql creates them in a new index (CREATE TABLE IF
 * NOT EXISTS leaves an existing table as it is), these add them to a table made by an older
 * version. A column already there is left alone, so the steps are idempotent like schema.sql. */
static const struct { const char *table, *column, *decl; } added_columns[] = {
  {"instances", "pixel_spacing", "TEXT"},            /* version 5 */
  {"instances", "image_orientation", "TEXT"},        /* version 5 */
  {"access_log", "token_name", "TEXT NOT NULL DEFAULT ''"},  /* version 5 */
  {"series", "urgency", "TEXT NOT NULL DEFAULT ''"},         /* version 6 */
  {"series", "wanted_at", "REAL"},                           /* version 6 */
  {"jobs", "urgency", "TEXT NOT NULL DEFAULT ''"},           /* version 6 */
  {"jobs", "wanted_at", "REAL"},                             /* version 6 */
};

/* 1 if table exists without column (the column must be added), 0 if not, TP_EDB on error. */
static int column_missing(sqlite3 *db, const char *table, const char *column)
{
  sqlite3_stmt *st = NULL;
  int found_table = 0, found = 0;
  if (sqlite3_prepare_v2(db, "SELECT name FROM pragma_table_info(?1)", -1, &st, NULL) != SQLITE_OK) return TP_EDB;
  sqlite3_bind_text(st, 1, table, -1, SQLITE_STATIC);
  int rc;
  while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
    found_table = 1;
    if (strcmp((const char *)sqlite3_column_text(st, 0), column) == 0) found = 1;
  }
  sqlite3_finalize(st);
  if (rc != SQLITE_DONE) return TP_EDB;
  return found_table && !found;
}

static int apply_schema(sqlite3 *db, int *from, char *err, size_t errlen)
{
  sqlite3_stmt *st = NULL;
  int have = -1;
  if (sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &st, NULL) == SQLITE_OK &&
      sqlite3_step(st) == SQLITE_ROW)
    have = sqlite3_column_int(st, 0);
  sqlite3_finalize(st);
  if (have < 0) return dberr(db, err, errlen, "reading user_version");
  int want = schema_version();
  *from = have;
  if (have > want) {
    if (err && errlen)
      snprintf(err, errlen, "index schema version %d is newer than this tetrapacsd's (%d)", have, want);
    return TP_EDB;
  }
  if (have == want) return 0;
  /* schema.sql is idempotent (IF NOT EXISTS) and ends by setting user_version */
  if (exec(db, "BEGIN IMMEDIATE", err, errlen)) return TP_EDB;
  for (size_t i = 0; i < sizeof added_columns / sizeof added_columns[0]; i++) {
    int m = column_missing(db, added_columns[i].table, added_columns[i].column);
    char sql[256];
    snprintf(sql, sizeof sql, "ALTER TABLE %s ADD COLUMN %s %s", added_columns[i].table, added_columns[i].column,
             added_columns[i].decl);
    if (m < 0 || (m == 1 && exec(db, sql, err, errlen))) {
      if (m < 0) dberr(db, err, errlen, "reading the table's columns");
      exec(db, "ROLLBACK", NULL, 0);
      return TP_EDB;
    }
  }
  if (exec(db, schema_sql(), err, errlen)) { exec(db, "ROLLBACK", NULL, 0); return TP_EDB; }
  if (exec(db, "COMMIT", err, errlen)) return TP_EDB;
  log_info("idx", "schema applied from_version=%d to_version=%d", have, want);
  return 0;
}

static int open_conn(const char *path, sqlite3 **db, const char *sync, char *err, size_t errlen)
{
  int rc = sqlite3_open_v2(path, db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, NULL);
  if (rc != SQLITE_OK) {
    if (err && errlen) snprintf(err, errlen, "%s: %s", path, *db ? sqlite3_errmsg(*db) : "cannot open");
    return TP_EDB;
  }
  sqlite3_busy_timeout(*db, 10000);
  if (exec(*db, "PRAGMA journal_mode=WAL", err, errlen) ||
      exec(*db, sync, err, errlen) ||
      exec(*db, "PRAGMA foreign_keys=ON", err, errlen))
    return TP_EDB;
  return 0;
}

/* fsync of an existing file (the index after a copy or a restore may still be in the page
 * cache: make it durable before anything is acknowledged on top of it). */
static int fsync_file(const char *path)
{
  int fd = open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return errno == ENOENT ? 0 : TP_EIO;
  int rc = fsync(fd) == 0 ? 0 : TP_EIO;
  close(fd);
  return rc;
}

/* SQLite's memory statistics take a process-wide mutex on every allocation, which the API's
 * readers (one connection per HTTP thread) then contend for; nothing here reads them. Only
 * possible before SQLite initialises (later: SQLITE_MISUSE, harmless). */
static void sqlite_global_config(void) { sqlite3_config(SQLITE_CONFIG_MEMSTATUS, 0); }

int idx_sqlite_open(const char *path, struct idx **out, char *err, size_t errlen)
{
  static pthread_once_t once = PTHREAD_ONCE_INIT;
  static uint64_t opens;
  pthread_once(&once, sqlite_global_config);
  *out = NULL;
  struct idx_sqlite *x = calloc(1, sizeof *x);
  if (!x) return TP_ENOMEM;
  /* each open starts its generations in a range of its own, so that an answer cached for an
   * index closed before never matches one opened later at the same address */
  x->generation = __atomic_add_fetch(&opens, 1, __ATOMIC_RELAXED) << 40;
  x->base.ops = &sqlite_ops;
  pthread_mutex_init(&x->rmu, NULL);
  pthread_mutex_init(&x->mu, NULL);
  pthread_cond_init(&x->work_cv, NULL);
  pthread_cond_init(&x->ckpt_cv, NULL);
  pthread_cond_init(&x->sync_cv, NULL);
  pthread_cond_init(&x->synced_cv, NULL);
  pthread_mutex_init(&x->fdmu, NULL);
  x->wal_fd = -1;
  int rc = TP_EDB;
  {
    const char *wal = x->wal_path;
    snprintf(x->wal_path, sizeof x->wal_path, "%s-wal", path);
    if (fsync_file(path) || fsync_file(wal)) {
      snprintf(err, errlen, "%s: cannot fsync: %s", path, strerror(errno));
      rc = TP_EIO;
      goto fail;
    }
  }
  if ((rc = open_conn(path, &x->w, "PRAGMA synchronous=FULL", err, errlen))) goto fail;
  /* a file that is not a database fails here, with SQLite's message; the schema's commit is
   * flushed inside COMMIT (no syncer yet) */
  if ((rc = apply_schema(x->w, &x->from_version, err, errlen))) goto fail;
  /* The WAL goes into the database file, which is fsynced, before anything new is acknowledged:
   * after a failed WAL flush (the reason a previous run stopped taking writes) the kernel may
   * hold committed frames in its cache, marked clean but not on disk, so no fsync would ever
   * write them, and new commits would be chained after frames a power loss can drop. The
   * checkpoint reads them (from the cache) and writes them where they are flushed. */
  {
    int log = 0, done = 0;
    int crc = sqlite3_wal_checkpoint_v2(x->w, NULL, SQLITE_CHECKPOINT_TRUNCATE, &log, &done);
    if (crc == SQLITE_BUSY)
      log_warn("idx", "start-up checkpoint incomplete (another process reads the index) frames=%d copied=%d", log, done);
    else if (crc != SQLITE_OK) {
      snprintf(err, errlen, "%s: start-up checkpoint failed: %s", path, sqlite3_errmsg(x->w));
      rc = TP_EIO;
      goto fail;
    }
  }
  /* from now on the writer does not flush at COMMIT: the syncer does (see DESIGN) */
  if ((rc = exec(x->w, "PRAGMA synchronous=NORMAL", err, errlen))) goto fail;
  if ((rc = open_conn(path, &x->r, "PRAGMA synchronous=FULL", err, errlen))) goto fail;
  if ((rc = open_conn(path, &x->c, "PRAGMA synchronous=FULL", err, errlen))) goto fail;
  if (!(x->readers = calloc(NREADERS, sizeof *x->readers))) { rc = TP_ENOMEM; goto fail; }
  if (!(x->touched = calloc(STUDY_SLOTS, sizeof *x->touched))) { rc = TP_ENOMEM; goto fail; }
  for (int i = 0; i < NREADERS; i++) pthread_mutex_init(&x->readers[i].mu, NULL);
  for (int i = 0; i < NREADERS; i++)
    if ((rc = open_conn(path, &x->readers[i].db, "PRAGMA query_only=1", err, errlen))) goto fail;
  /* a bigger page cache for the writer: the unique sop_uid index of a large index is touched
   * at random */
  if ((rc = exec(x->w, "PRAGMA cache_size=-65536", err, errlen))) goto fail;
  sqlite3_wal_hook(x->w, on_wal, x);
  struct { sqlite3 *db; const char *sql; sqlite3_stmt **st; } prep[] = {
    {x->w, SQL_PATIENT_PK, &x->s_patient_pk}, {x->w, SQL_STUDY_PK, &x->s_study_pk},
    {x->w, SQL_PATIENT, &x->s_patient}, {x->w, SQL_STUDY, &x->s_study},
    {x->w, SQL_SERIES, &x->s_series},   {x->w, SQL_INSERT, &x->s_insert},
    {x->w, SQL_REPLACE, &x->s_replace}, {x->w, SQL_SWEEP, &x->s_sweep},
    {x->r, SQL_FIND, &x->s_find},       {x->r, SQL_COUNTS, &x->s_counts},
    {x->w, SQL_SETFILE, &x->s_setfile}, {x->r, SQL_NEWEST, &x->s_newest},
    {x->r, SQL_SINCE, &x->s_since},     {x->w, SQL_REMOVE, &x->s_remove},
    {x->w, SQL_DEC, &x->s_dec},
    {x->r, SQL_SERIES_GET, &x->s_series_get}, {x->r, SQL_SERIES_FILES, &x->s_series_files},
    {x->w, "BEGIN IMMEDIATE", &x->s_begin}, {x->w, "COMMIT", &x->s_commit},
    {x->w, "SAVEPOINT one", &x->s_savepoint}, {x->w, "RELEASE one", &x->s_release},
    {x->w, "ROLLBACK TO one", &x->s_rollback_to},
  };
  for (size_t i = 0; i < sizeof prep / sizeof prep[0]; i++)
    if (sqlite3_prepare_v3(prep[i].db, prep[i].sql, -1, SQLITE_PREPARE_PERSISTENT, prep[i].st, NULL) != SQLITE_OK) {
      rc = dberr(prep[i].db, err, errlen, "prepare");
      goto fail;
    }
  if (pthread_create(&x->committer, NULL, committer_main, x) != 0) { rc = TP_EINTERNAL; goto fail; }
  x->started = 1;
  /* the WAL exists now (WAL mode opens it with the first transaction): its descriptor is opened
   * here, once, not at the first flush */
  {
    int fd = wal_fd_live(x);
    if (fd >= 0) close(fd);
  }
  for (int i = 0; i < NSYNCERS; i++) {
    if (pthread_create(&x->syncer[i], NULL, syncer_main, x) != 0) { rc = TP_EINTERNAL; goto fail; }
    x->n_syncers++;
  }
  if (pthread_create(&x->checkpointer, NULL, checkpointer_main, x) != 0) { rc = TP_EINTERNAL; goto fail; }
  x->ckpt_started = 1;
  *out = &x->base;
  return 0;
fail:
  sq_close(&x->base);
  return rc;
}

long idx_sqlite_commits(const struct idx *ix)
{
  const struct idx_sqlite *x = (const struct idx_sqlite *)ix;
  return x->commits;
}

long idx_sqlite_wal_syncs(struct idx *ix)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  pthread_mutex_lock(&x->mu);
  long n = x->wal_syncs;
  pthread_mutex_unlock(&x->mu);
  return n;
}

void idx_sqlite_set_sync_hook(struct idx *ix, int (*hook)(void *arg, int wal_fd), void *arg)
{
  struct idx_sqlite *x = (struct idx_sqlite *)ix;
  pthread_mutex_lock(&x->mu);
  x->sync_hook = hook;
  x->sync_hook_arg = arg;
  pthread_mutex_unlock(&x->mu);
}
