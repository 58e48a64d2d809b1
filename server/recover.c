/* recover: reconciliation after an unclean stop (see recover.h). */
#include "recover.h"

#include "log.h"
#include "tp_err.h"
#include "uid.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

struct ctx {
  struct store *st;
  struct idx *ix;
  struct recover_stats *s;
  int legacy;   /* the crash was a version-1/2 binary's (idx_schema_from): its rule (see recover.h) */
};

static int check_row(void *arg, const struct idx_row *r)
{
  struct ctx *c = arg;
  char abs[STORE_PATH_MAX], hash[STORE_HASH_HEX];
  int64_t size = 0;
  c->s->rows_checked++;
  if (store_abs_path(c->st, r->path, abs, sizeof abs)) return 0;
  int rc = store_hash_file(abs, &size, hash);
  if (rc == TP_ENOENT) {
    /* the row committed while its file's new name was being fsynced and the name did not
     * survive: never acknowledged (Success waits for both), so the row goes. The series
     * directory exists in that case (directories are created durably first); a row whose
     * directory is missing too was not written by this crash and is only reported. */
    char dir[STORE_PATH_MAX];
    snprintf(dir, sizeof dir, "%s", abs);
    char *slash = strrchr(dir, '/');
    struct stat sb;
    if (slash) *slash = 0;
    if (slash && stat(dir, &sb) == 0 && S_ISDIR(sb.st_mode)) {
      if ((rc = idx_remove(c->ix, r->sop_uid)) && rc != TP_ENOENT) return rc;
      c->s->rows_removed++;
      log_warn("recover", "removed row whose file did not survive (never acknowledged) sop=%s path=%s",
               r->sop_uid, r->path);
    } else if (c->s->rows_missing_file++ < 10) {
      log_error("recover", "indexed instance has no file sop=%s path=%s", r->sop_uid, r->path);
    }
    return 0;
  }
  if (rc) return rc;
  if (size == r->size && strcmp(hash, r->hash) == 0) return 0;
  int old_kind = strlen(r->hash) == 64;  /* SHA-256, schema version 1 */
  if (old_kind && size == r->size) {
    /* another hash kind is not another file: the bytes decide (the old kind computed again) */
    char sha[STORE_HASH_HEX];
    if (store_hash_file_v1(abs, sha) == 0 && strcmp(sha, r->hash) == 0) {
      if ((rc = idx_set_file(c->ix, r->sop_uid, size, hash))) return rc;
      c->s->rows_upgraded++;
      log_info("recover", "file intact, SHA-256 row given its XXH3-128 sop=%s hash=%s", r->sop_uid, hash);
      return 0;
    }
  }
  if (c->legacy) {
    /* version 1/2 order: a replacement was fsynced and renamed over the old name before its
     * row was updated, so a file that differs from its row is complete: the row follows it */
    if ((rc = idx_set_file(c->ix, r->sop_uid, size, hash))) return rc;
    c->s->rows_fixed++;
    log_warn("recover", "row updated to its replaced file sop=%s size=%lld hash=%s", r->sop_uid,
             (long long)size, hash);
    return 0;
  }
  if (old_kind) {
    /* no crash of this version writes a SHA-256 row or renames over a row's file: damage from
     * elsewhere, reported and left as it is */
    c->s->rows_mismatch++;
    log_error("recover", "file differs from its SHA-256 row (not a crash state) sop=%s path=%s", r->sop_uid, r->path);
    return 0;
  }
  /* version 3 order: only a new instance's file is named (and its row committed) before its
   * data is durable, and a replacement never takes the name of a file a row points at; so a
   * file that differs from its row is a new instance whose data did not reach the disk (torn,
   * zero-filled or short), never acknowledged: row and file go */
  if ((rc = idx_remove(c->ix, r->sop_uid)) && rc != TP_ENOENT) return rc;
  if (unlink(abs) == 0) store_sync_dir(c->st, r->path, NULL, 0);
  c->s->rows_torn++;
  log_warn("recover",
           "removed row and file whose data did not reach the disk (new instance, never acknowledged) "
           "sop=%s path=%s size=%lld row_size=%lld", r->sop_uid, r->path, (long long)size, (long long)r->size);
  return 0;
}

/* DATA/dicom/<study>/<series>/<sop>.dcm: remove files modified since `since` without a row. */
static int scan_series(struct ctx *c, const char *study, const char *series, double since)
{
  char dir[STORE_PATH_MAX], rel[STORE_PATH_MAX], abs[STORE_PATH_MAX];
  if (snprintf(rel, sizeof rel, "dicom/%s/%s", study, series) >= (int)sizeof rel) return 0;
  if (store_abs_path(c->st, rel, dir, sizeof dir)) return 0;
  struct stat ds;
  /* a rename into the directory updates its mtime: one untouched since before the window
   * cannot hold an orphan of the crash */
  if (stat(dir, &ds) != 0 || !S_ISDIR(ds.st_mode) || (double)ds.st_mtime + 1.0 < since) return 0;
  DIR *d = opendir(dir);
  if (!d) return 0;
  struct dirent *e;
  int removed = 0;
  while ((e = readdir(d))) {
    if (e->d_name[0] == '.') continue;
    struct stat sb;
    if (fstatat(dirfd(d), e->d_name, &sb, AT_SYMLINK_NOFOLLOW) != 0 || !S_ISREG(sb.st_mode)) continue;
    char sop[80];
    int ours = store_sop_of_name(e->d_name, sop, sizeof sop) == 0;
    int recent = (double)sb.st_mtime + 1.0 >= since;
    /* a file from before the window is looked at only if it is ours: a replaced file whose
     * row already names its replacement (crash before the replaced file's unlink) is old */
    if (!recent && !ours) continue;
    if (recent) c->s->files_checked++;
    struct idx_found f;
    int indexed = 0, other_name = 0;
    if (ours && idx_find(c->ix, sop, &f) == 0) {
      if (snprintf(rel, sizeof rel, "dicom/%s/%s/%s", study, series, e->d_name) < (int)sizeof rel) {
        indexed = strcmp(f.path, rel) == 0;
        /* the row names this SOP's other file in this directory */
        size_t pl = strlen(rel) - strlen(e->d_name);
        other_name = !indexed && strncmp(f.path, rel, pl) == 0 && strchr(f.path + pl, '/') == NULL;
      }
    }
    if (indexed || (!recent && !other_name)) continue;
    if (snprintf(abs, sizeof abs, "%s/%s", dir, e->d_name) >= (int)sizeof abs) continue;
    if (unlink(abs) == 0) {
      removed++;
      c->s->orphans_removed++;
      if (other_name)
        log_warn("recover", "removed the other file of an indexed instance (a replacement not acknowledged, or "
                 "the file it replaced) path=%s/%s/%s indexed=%s", study, series, e->d_name, f.path);
      else
        log_warn("recover", "removed file without index row (never acknowledged) path=%s/%s/%s", study, series,
                 e->d_name);
    }
  }
  closedir(d);
  if (removed) store_sync_dir_path(dir);
  return 0;
}

static int scan(struct ctx *c, double since)
{
  char dicom[STORE_PATH_MAX];
  if (store_abs_path(c->st, "dicom", dicom, sizeof dicom)) return TP_EPATH;
  DIR *ds = opendir(dicom);
  if (!ds) return errno == ENOENT ? 0 : TP_EIO;
  struct dirent *a;
  while ((a = readdir(ds))) {
    if (a->d_name[0] == '.') continue;
    char sdir[STORE_PATH_MAX];
    if (snprintf(sdir, sizeof sdir, "%s/%s", dicom, a->d_name) >= (int)sizeof sdir) continue;
    DIR *dser = opendir(sdir);
    if (!dser) continue;
    struct dirent *b;
    while ((b = readdir(dser))) {
      if (b->d_name[0] == '.') continue;
      scan_series(c, a->d_name, b->d_name, since);
    }
    closedir(dser);
  }
  closedir(ds);
  return 0;
}

int recover_run(struct store *st, struct idx *ix, double window_s, struct recover_stats *out)
{
  memset(out, 0, sizeof *out);
  int from = idx_schema_from(ix);
  struct ctx c = {st, ix, out, from > 0 && from < 3};
  if (c.legacy) log_info("recover", "index from schema version %d: that version's recovery rule applies", from);
  double newest = 0, since = 0;
  int rc = idx_newest(ix, &newest);
  if (rc == 0) since = newest - window_s;
  else if (rc != TP_ENOENT) return rc;
  /* only rows being written at the crash can disagree with their file: at most one per
   * association, so the most recent few thousand rows of the window are enough */
  if (rc == 0 && (rc = idx_each_since(ix, since, 4096, check_row, &c))) return rc;
  return scan(&c, since);
}
