/* ingest: validation, duplicates, free space and durable storing of one instance
 * (see ingest.h). Order of the checks: UIDs (0xC000), dataset vs command (0xA900), native
 * pixel length (0xA900), free space (0xA700); then the duplicate rule at commit time.
 *
 * DESIGN. Instances with the same SOP Instance UID are serialised by a striped mutex held from
 * the duplicate lookup to the index commit, so that two associations sending the same SOP at
 * once cannot both believe they are first. Different SOPs almost never share a stripe, so
 * concurrent associations still commit together (group commit in the index).
 * A duplicate SOP Instance UID is identical only if its bytes are: the content hash (XXH3-128,
 * see store.h) is the fast "different" answer, and equal hashes are confirmed by comparing the
 * new file with the stored one (store_same_content) before anything is skipped.
 *
 * Durability order (sync: file, the default; schema version 3). The receiver's file arrives
 * closed but not fsynced (store_writer_seal).
 * - A NEW instance (no row for its SOP): renamed to <sop>.dcm at once, then three things at the
 *   same time: the file's fsync on the association's thread, its series directory's fsync on a
 *   short-lived thread, and the row's commit in the index's group commit (idx_put_overlap),
 *   which returns once that commit's WAL frames are flushed too (the flush runs off the
 *   committer: idx_sqlite.c DESIGN). Success only when all three are done, so an acknowledged
 *   instance has its data, name and row on disk. The serial chain is one flush latency instead
 *   of two (file fsync, then directory fsync beside the WAL commit). A crash in between can
 *   leave a row whose file's data did not reach the disk: recover.c finds it (size or hash
 *   differ) and removes row and file, which were never acknowledged. If the fsync fails after
 *   the row committed, row and file are removed before the refusal, so that a retry is stored
 *   anew and not found "identical" to pages that may never reach the disk.
 * - A REPLACEMENT (duplicates=replace, different bytes): never renamed over the file its row
 *   names: the file is fsynced first, renamed to the SOP's other name (<sop>.r.dcm or <sop>.dcm,
 *   store_rel_path_alt), its directory fsynced, and only then is the row updated to it; the
 *   replaced file is removed after that. The row therefore always names a complete file, and a
 *   crash at any point leaves the acknowledged instance (old or new) intact; recover.c removes the
 *   other name's file. This is what lets recovery call every differing row "torn new instance".
 * - Duplicates kept or identical: the new file is discarded without ever being fsynced.
 * - sync: filesystem: rename (a replacement to the other name), one syncfs, then the row (its
 *   commit and its own WAL flush: the row is never committed before the syncfs that covers its
 *   file, and its WAL flush starts after its commit; see store.c).
 * - ingest_commit (a file already fsynced by store_seal): as a new instance without the fsync. */
#include "ingest.h"

#include "jobq.h"
#include "log.h"
#include "metrics.h"
#include "sched.h"
#include "tp_err.h"
#include "uid.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/time.h>

#define STRIPES 256

struct ingest {
  struct idx *ix;
  struct store *st;
  struct ingest_opts o;
  pthread_mutex_t stripe[STRIPES];
};

int ingest_new(struct idx *ix, struct store *st, const struct ingest_opts *o, struct ingest **out)
{
  struct ingest *g = calloc(1, sizeof *g);
  if (!g) return TP_ENOMEM;
  g->ix = ix;
  g->st = st;
  g->o = *o;
  for (int i = 0; i < STRIPES; i++) pthread_mutex_init(&g->stripe[i], NULL);
  *out = g;
  return 0;
}

void ingest_free(struct ingest *g)
{
  if (!g) return;
  for (int i = 0; i < STRIPES; i++) pthread_mutex_destroy(&g->stripe[i]);
  free(g);
}

int ingest_tmp_path(struct ingest *g, char *buf, size_t n) { return store_tmp_path(g->st, buf, n); }

static int refuse(struct ingest_result *r, unsigned status, int code, const char *fmt, const char *a, const char *b)
{
  r->status = status;
  r->outcome = INGEST_REFUSED;
  /* ErrorComment is LO (64 characters): longer text is cut */
  if (snprintf(r->comment, sizeof r->comment, fmt, a, b) >= (int)sizeof r->comment)
    r->comment[sizeof r->comment - 1] = 0;
  return code;
}

static int empty(const char *s) { return !s || !*s; }

uint64_t ingest_expected_pixel_bytes(const struct ingest_attrs *a)
{
  if (a->rows <= 0 || a->columns <= 0 || a->bits_allocated <= 0) return 0;
  uint64_t spp = a->samples_per_pixel > 0 ? (uint64_t)a->samples_per_pixel : 1;
  uint64_t frames = a->frames > 0 ? (uint64_t)a->frames : 1;
  uint64_t px = (uint64_t)a->rows * (uint64_t)a->columns;  /* < 2^32 (both US) */
  if (spp > 4 || frames > (1ull << 31) || a->bits_allocated > 64) return 0;
  uint64_t samples = px * spp * frames;  /* < 2^65 guarded below */
  if (samples / spp / frames != px) return 0;
  if (a->bits_allocated % 8 == 0) return samples * (uint64_t)(a->bits_allocated / 8);
  return (samples * (uint64_t)a->bits_allocated + 7) / 8;  /* e.g. 1-bit overlays/segmentations */
}

static int check_uid(struct ingest_result *r, const char *name, const char *v)
{
  int rc = uid_check(v);
  if (rc == TP_EMISSING) return refuse(r, INGEST_CANNOT_PROCESS, rc, "%s missing or empty%s", name, "");
  if (rc) return refuse(r, INGEST_CANNOT_PROCESS, rc, "invalid %s (%s)", name, uid_reason(v));
  return 0;
}

int ingest_check_space(struct ingest *g, int64_t bytes, struct ingest_result *r)
{
  memset(r, 0, sizeof *r);
  int64_t free_mb;
  if (store_free_mb(g->st, &free_mb) != 0)
    return refuse(r, INGEST_OUT_OF_RES, TP_EIO, "cannot read free disk space%s%s", "", "");
  int64_t need_mb = (bytes > 0 ? bytes : 0) / (1024 * 1024);
  if (free_mb - need_mb < g->o.min_free_mb) {
    char f[24], m[24];
    snprintf(f, sizeof f, "%lld", (long long)free_mb);
    snprintf(m, sizeof m, "%lld", (long long)g->o.min_free_mb);
    return refuse(r, INGEST_OUT_OF_RES, TP_ENOSPC, "disk nearly full: %s MB free, min %s MB", f, m);
  }
  r->status = INGEST_SUCCESS;
  return 0;
}

int ingest_check(struct ingest *g, const struct ingest_attrs *a, struct ingest_result *r)
{
  int rc;
  memset(r, 0, sizeof *r);
  if ((rc = check_uid(r, "SOPClassUID", a->sop_class))) return rc;
  if ((rc = check_uid(r, "SOPInstanceUID", a->sop_uid))) return rc;
  if ((rc = check_uid(r, "StudyInstanceUID", a->study_uid))) return rc;
  if ((rc = check_uid(r, "SeriesInstanceUID", a->series_uid))) return rc;
  if (empty(a->cmd_sop_class) || strcmp(a->cmd_sop_class, a->sop_class) != 0)
    return refuse(r, INGEST_MISMATCH, TP_EMISMATCH, "SOPClassUID differs from the C-STORE command%s%s", "", "");
  if (empty(a->cmd_sop_uid) || strcmp(a->cmd_sop_uid, a->sop_uid) != 0)
    return refuse(r, INGEST_MISMATCH, TP_EMISMATCH, "SOPInstanceUID differs from the C-STORE command%s%s", "", "");
  if (a->has_pixel_data && !a->pixel_encapsulated) {
    uint64_t want = ingest_expected_pixel_bytes(a);
    if (want == 0)
      return refuse(r, INGEST_MISMATCH, TP_EPIXEL, "pixel data without valid Rows/Columns/BitsAllocated%s%s", "", "");
    if (a->pixel_length < want) {
      char got[24], exp[24];
      snprintf(got, sizeof got, "%llu", (unsigned long long)a->pixel_length);
      snprintf(exp, sizeof exp, "%llu", (unsigned long long)want);
      return refuse(r, INGEST_MISMATCH, TP_EPIXEL, "pixel data %s bytes, attributes need %s", got, exp);
    }
  }
  return ingest_check_space(g, a->dataset_bytes, r);
}

static double now_s(void)
{
  struct timeval tv;
  gettimeofday(&tv, NULL);
  return (double)tv.tv_sec + tv.tv_usec / 1e6;
}

static unsigned stripe_of(const char *s)
{
  unsigned h = 2166136261u;  /* FNV-1a */
  for (; *s; s++) h = (h ^ (unsigned char)*s) * 16777619u;
  return h % STRIPES;
}

/* The series' urgency and requested time from the instance's tags (ingest.h). An unreadable
 * date/time is never trusted: it is left out, with one log line per series (the last series
 * logged is remembered, so a series of 142 instances logs once). */
static pthread_mutex_t want_mu = PTHREAD_MUTEX_INITIALIZER;
static char want_logged[65];

static void fill_urgency(struct idx_instance *in, const struct ingest_attrs *a)
{
  enum jobq_urgency u = jobq_urgency_parse(a->priority);
  if (u == JOBQ_URG_NONE && a->dimse_high) u = JOBQ_URG_HIGH;
  in->urgency = jobq_urgency_name(u);
  double t = 0;
  int rc = sched_dicom_time(a->want_date, a->want_time, a->tz_offset, NULL, &t);
  in->wanted_at = rc == 0 ? t : 0;
  if (rc == TP_EINVAL || (a->priority && *a->priority && u == JOBQ_URG_NONE)) {
    pthread_mutex_lock(&want_mu);
    int fresh = strcmp(want_logged, a->series_uid ? a->series_uid : "") != 0;
    if (fresh) snprintf(want_logged, sizeof want_logged, "%s", a->series_uid ? a->series_uid : "");
    pthread_mutex_unlock(&want_mu);
    if (fresh && rc == TP_EINVAL)
      log_warn("ingest", "requested time ignored (unreadable) series=%s date=\"%s\" time=\"%s\" offset=\"%s\"",
               a->series_uid, a->want_date ? a->want_date : "", a->want_time ? a->want_time : "",
               a->tz_offset ? a->tz_offset : "");
    if (fresh && a->priority && *a->priority && u == JOBQ_URG_NONE)
      log_warn("ingest", "priority ignored (not a defined term) series=%s priority=\"%s\"", a->series_uid, a->priority);
  }
}

static void fill_row(struct idx_instance *in, const struct ingest_attrs *a, const char *rel,
                     int64_t size, const char *hash)
{
  memset(in, 0, sizeof *in);
  in->patient_id = a->patient_id;
  in->patient_name = a->patient_name;
  in->study_uid = a->study_uid;
  in->study_date = a->study_date;
  in->study_description = a->study_description;
  in->accession_number = a->accession_number;
  in->series_uid = a->series_uid;
  in->modality = a->modality;
  in->series_description = a->series_description;
  in->has_series_number = a->has_series_number;
  in->series_number = a->series_number;
  in->sop_uid = a->sop_uid;
  in->sop_class_uid = a->sop_class;
  in->transfer_syntax_uid = a->transfer_syntax_uid;
  in->has_instance_number = a->has_instance_number;
  in->instance_number = a->instance_number;
  in->image_position = a->image_position;
  in->pixel_spacing = a->pixel_spacing;
  in->image_orientation = a->image_orientation;
  in->rows = a->rows;
  in->columns = a->columns;
  in->path = rel;
  in->size = size;
  in->hash = hash;
  in->received_at = now_s();
  fill_urgency(in, a);
}

int ingest_open_writer(struct ingest *g, int need_sync_fd, struct store_writer **out, char *path, size_t n)
{
  return store_writer_open(g->st, need_sync_fd, out, path, n);
}

/* Durability of the file being committed. */
enum file_state {
  FILE_SYNCED,     /* fsynced already (store_seal, ingest_commit) */
  FILE_UNSYNCED,   /* written and closed, not fsynced (store_writer_seal): see DESIGN */
  FILE_SYNCFS      /* sync: filesystem, one syncfs through sync_fd after the rename */
};

static int commit_file(struct ingest *g, const struct ingest_attrs *a, const char *tmp, int64_t size,
                       const char *hash, enum file_state fs, int sync_fd, struct ingest_result *r);

int ingest_commit(struct ingest *g, const struct ingest_attrs *a, const char *tmp, struct ingest_result *r)
{
  char err[512], hash[STORE_HASH_HEX];
  int64_t size = 0;
  int rc;
  if ((rc = store_seal(tmp, &size, hash, err, sizeof err))) {
    store_discard(tmp);
    memset(r, 0, sizeof *r);
    log_error("ingest", "cannot seal file sop=%s error=\"%s\"", a->sop_uid, err);
    return refuse(r, INGEST_OUT_OF_RES, rc, "cannot write the file%s%s", "", "");
  }
  return commit_file(g, a, tmp, size, hash, FILE_SYNCED, -1, r);
}

/* The new instance's three flushes, at the same time: the file's fsync (unless done already) on
 * the association's thread, its series directory's fsync on a thread of its own, while the
 * committer commits the row (idx_put_overlap). */
struct new_arg {
  struct store *st;
  const char *rel;
  int file_synced, dir_rc;
  double file_ms, dir_ms;  /* debug timings */
  char err[256], derr[256];
};

static void *sync_dir_main(void *arg)
{
  struct new_arg *a = arg;
  double t0 = now_s();
  a->dir_rc = store_sync_dir(a->st, a->rel, a->derr, sizeof a->derr);
  a->dir_ms = (now_s() - t0) * 1e3;
  return NULL;
}

static int sync_new(void *arg)
{
  struct new_arg *a = arg;
  char abs[STORE_PATH_MAX];
  int rc = 0;
  if (a->file_synced) return store_sync_dir(a->st, a->rel, a->err, sizeof a->err);
  pthread_t t;
  int threaded = pthread_create(&t, NULL, sync_dir_main, a) == 0;
  if (!threaded) sync_dir_main(a);
  double t0 = now_s();
  if (store_abs_path(a->st, a->rel, abs, sizeof abs)) rc = TP_EPATH;
  else rc = store_sync_file(abs, a->err, sizeof a->err);
  a->file_ms = (now_s() - t0) * 1e3;
  if (threaded) pthread_join(t, NULL);
  if (!rc && a->dir_rc) {
    rc = a->dir_rc;
    snprintf(a->err, sizeof a->err, "%s", a->derr);
  }
  return rc;
}

/* Removes a new instance's file (and row, if indexed) that cannot be acknowledged. Under the
 * stripe lock. */
static void drop_new(struct ingest *g, const char *sop, const char *rel, int indexed)
{
  char abs[STORE_PATH_MAX];
  if (indexed) {
    int rc = idx_remove(g->ix, sop);
    if (rc && rc != TP_ENOENT) log_error("ingest", "cannot remove the row sop=%s error=%s", sop, tp_strerror(rc));
  }
  if (store_abs_path(g->st, rel, abs, sizeof abs) == 0) store_discard(abs);
}

static int commit_file(struct ingest *g, const struct ingest_attrs *a, const char *tmp, int64_t size,
                       const char *hash, enum file_state fs, int sync_fd, struct ingest_result *r)
{
  char rel[STORE_PATH_MAX], err[512];
  int rc;
  double t_start = now_s();
  memset(r, 0, sizeof *r);
  if ((rc = store_rel_path(a->study_uid, a->series_uid, a->sop_uid, rel, sizeof rel))) {
    store_discard(tmp);
    store_sync_drop(sync_fd);
    return refuse(r, INGEST_CANNOT_PROCESS, rc, "invalid UID for a file name%s%s", "", "");
  }
  unsigned k = stripe_of(a->sop_uid);
  pthread_mutex_lock(&g->stripe[k]);
  struct idx_found old;
  int have = idx_find(g->ix, a->sop_uid, &old);
  enum idx_put_mode mode = IDX_PUT_NEW;
  if (have == 0) {
    int same = 0;
    /* equal hashes (or an old row's SHA-256, which cannot be compared with XXH3-128) are only a
     * candidate: the bytes decide (a crafted XXH3 collision must not pass for the stored file) */
    if (strcmp(old.hash, hash) == 0 || strlen(old.hash) != strlen(hash)) {
      char abs[STORE_PATH_MAX];
      same = store_abs_path(g->st, old.path, abs, sizeof abs) == 0 ? store_same_content(abs, tmp) : TP_EPATH;
      if (same < 0 && same != TP_EIO) same = TP_EIO;
      if (same == TP_EIO) {
        /* the stored file cannot be read: answer nothing the comparison cannot back */
        store_discard(tmp);
        store_sync_drop(sync_fd);
        pthread_mutex_unlock(&g->stripe[k]);
        log_error("ingest", "cannot compare a duplicate with the stored file sop=%s path=%s", a->sop_uid, old.path);
        return refuse(r, INGEST_OUT_OF_RES, TP_EIO, "cannot read the stored duplicate%s%s", "", "");
      }
      if (!same && strcmp(old.hash, hash) == 0)
        log_warn("ingest", "duplicate with the same XXH3-128 but different bytes (a collision) sop=%s hash=%s",
                 a->sop_uid, hash);
    }
    if (same == 1) {
      store_discard(tmp);
      store_sync_drop(sync_fd);
      pthread_mutex_unlock(&g->stripe[k]);
      r->status = INGEST_SUCCESS;
      r->outcome = INGEST_DUP_SAME;
      snprintf(r->path, sizeof r->path, "%s", old.path);
      log_info("ingest", "duplicate identical, unchanged sop=%s", a->sop_uid);
      return 0;
    }
    if (!g->o.replace) {
      store_discard(tmp);
      store_sync_drop(sync_fd);
      pthread_mutex_unlock(&g->stripe[k]);
      r->status = INGEST_SUCCESS;
      r->outcome = INGEST_DUP_KEPT;
      snprintf(r->path, sizeof r->path, "%s", old.path);
      log_warn("ingest", "duplicate with different content, first kept sop=%s stored_hash=%s new_hash=%s",
               a->sop_uid, old.hash, hash);
      return 0;
    }
    mode = IDX_PUT_REPLACE;
    /* a replacement never takes the name of the file it replaces (see DESIGN) */
    if (strcmp(old.path, rel) == 0 &&
        (rc = store_rel_path_alt(a->study_uid, a->series_uid, a->sop_uid, rel, sizeof rel))) {
      store_discard(tmp);
      store_sync_drop(sync_fd);
      pthread_mutex_unlock(&g->stripe[k]);
      return refuse(r, INGEST_CANNOT_PROCESS, rc, "invalid UID for a file name%s%s", "", "");
    }
    /* and it is durable before it has that name */
    if (fs == FILE_UNSYNCED && (rc = store_sync_file(tmp, err, sizeof err))) {
      store_discard(tmp);
      pthread_mutex_unlock(&g->stripe[k]);
      log_error("ingest", "cannot fsync a replacement sop=%s error=\"%s\"", a->sop_uid, err);
      return refuse(r, INGEST_OUT_OF_RES, rc, "cannot store the file durably%s%s", "", "");
    }
  } else if (have != TP_ENOENT) {
    store_discard(tmp);
    store_sync_drop(sync_fd);
    pthread_mutex_unlock(&g->stripe[k]);
    log_error("ingest", "index lookup failed sop=%s error=%s", a->sop_uid, tp_strerror(have));
    return refuse(r, INGEST_OUT_OF_RES, have, "index unavailable%s%s", "", "");
  }
  if ((rc = store_rename_in(g->st, tmp, rel, err, sizeof err))) {
    store_discard(tmp);
    store_sync_drop(sync_fd);
    pthread_mutex_unlock(&g->stripe[k]);
    log_error("ingest", "cannot place file sop=%s error=\"%s\"", a->sop_uid, err);
    return refuse(r, INGEST_OUT_OF_RES, rc, "cannot store the file%s%s", "", "");
  }
  struct idx_instance row;
  fill_row(&row, a, rel, size, hash);
  double tp = now_s();
  int sync_rc = 0;
  double na_file_ms = 0, na_dir_ms = 0;
  char serr[256] = "";
  if (fs == FILE_SYNCFS) {
    /* data, inode and name durable (syncfs), then the row */
    if ((sync_rc = store_syncfs(sync_fd, serr, sizeof serr)) == 0) rc = idx_put(g->ix, &row, mode, err, sizeof err);
  } else if (mode == IDX_PUT_REPLACE) {
    /* the file was fsynced before the rename; its name is durable before the row points at it,
     * so a committed row never names a file that might not be there (the replaced file stays
     * under its own name until the row no longer points at it) */
    if ((sync_rc = store_sync_dir(g->st, rel, serr, sizeof serr)) == 0) rc = idx_put(g->ix, &row, mode, err, sizeof err);
  } else {
    /* a new instance: file fsync, directory fsync and row commit at once; Success waits for
     * all three, and recover.c removes a row of the crash window whose file's name or data did
     * not survive (such an instance was never acknowledged) */
    struct new_arg na = {g->st, rel, fs == FILE_SYNCED, 0, 0, 0, "", ""};
    rc = idx_put_overlap(g->ix, &row, mode, sync_new, &na, &sync_rc, err, sizeof err);
    if (sync_rc) snprintf(serr, sizeof serr, "%s", na.err);
    na_file_ms = na.file_ms;
    na_dir_ms = na.dir_ms;
    if (rc == 0 && sync_rc) {
      /* indexed, but its bytes may never reach the disk (a failed fsync can leave the pages
       * clean): row and file go, so that a retry is stored anew rather than found identical */
      drop_new(g, a->sop_uid, rel, 1);
      pthread_mutex_unlock(&g->stripe[k]);
      log_error("ingest", "fsync failed, instance removed sop=%s error=\"%s\"", a->sop_uid, serr);
      return refuse(r, INGEST_OUT_OF_RES, sync_rc, "cannot store the file durably%s%s", "", "");
    }
  }
  log_debug("ingest", "timing sop=%s seal+place_ms=%.2f index_ms=%.2f file_fsync_ms=%.2f dir_fsync_ms=%.2f",
            a->sop_uid, (tp - t_start) * 1e3, (now_s() - tp) * 1e3, fs == FILE_UNSYNCED ? na_file_ms : 0.0,
            fs == FILE_UNSYNCED ? na_dir_ms : 0.0);
  if (sync_rc) {
    /* in place but of unknown durability, not indexed: not acknowledged. A new file goes; a
     * replacement under the other name goes too (the row still names the replaced file) */
    drop_new(g, a->sop_uid, rel, 0);
    pthread_mutex_unlock(&g->stripe[k]);
    log_error("ingest", "sync failed sop=%s error=\"%s\"", a->sop_uid, serr);
    return refuse(r, INGEST_OUT_OF_RES, sync_rc, "cannot store the file durably%s%s", "", "");
  }
  if (rc == TP_EUNFLUSHED && mode == IDX_PUT_REPLACE) {
    /* the row names the replacement now, but that may not survive a power loss: both files
     * stay (each complete and fsynced), so the row names an intact file either way; start-up
     * recovery removes the one it does not name */
    pthread_mutex_unlock(&g->stripe[k]);
    log_error("ingest", "index flush failed, replacement not acknowledged sop=%s error=\"%s\"", a->sop_uid, err);
    return refuse(r, INGEST_OUT_OF_RES, rc, "index write failed%s%s", "", "");
  }
  if (rc) {
    /* the file is in place but not indexed: it goes (a replacement has its own name, the row
     * still names the replaced file); still under the stripe lock, so that a concurrent copy
     * of this SOP cannot be hit. A new row that committed but was not flushed
     * (TP_EUNFLUSHED) goes too: the index still takes removals */
    drop_new(g, a->sop_uid, rel, rc == TP_EUNFLUSHED);
    pthread_mutex_unlock(&g->stripe[k]);
    log_error("ingest", "index write failed sop=%s error=\"%s\"", a->sop_uid, err);
    return refuse(r, INGEST_OUT_OF_RES, rc, "index write failed%s%s", "", "");
  }
  if (mode == IDX_PUT_REPLACE && strcmp(old.path, rel) != 0) {
    char abs[STORE_PATH_MAX];
    if (store_abs_path(g->st, old.path, abs, sizeof abs) == 0) store_discard(abs);
  }
  pthread_mutex_unlock(&g->stripe[k]);
  metrics_store_seconds(now_s() - t_start);
  r->status = INGEST_SUCCESS;
  r->outcome = mode == IDX_PUT_NEW ? INGEST_STORED : INGEST_REPLACED;
  snprintf(r->path, sizeof r->path, "%s", rel);
  if (mode == IDX_PUT_REPLACE)
    log_warn("ingest", "duplicate with different content, replaced sop=%s old_hash=%s new_hash=%s",
             a->sop_uid, old.hash, hash);
  else
    log_debug("ingest", "stored sop=%s size=%lld path=%s", a->sop_uid, (long long)size, rel);
  return 0;
}

int ingest_commit_sealed(struct ingest *g, const struct ingest_attrs *a, const char *tmp, int64_t size,
                         const char *hash, struct ingest_result *r)
{
  return commit_file(g, a, tmp, size, hash, FILE_UNSYNCED, -1, r);
}

int ingest_commit_unsynced(struct ingest *g, const struct ingest_attrs *a, const char *tmp, int64_t size,
                           const char *hash, int sync_fd, struct ingest_result *r)
{
  return commit_file(g, a, tmp, size, hash, FILE_SYNCFS, sync_fd, r);
}
