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
  if (size != r->size || strcmp(hash, r->hash) != 0) {
    if ((rc = idx_set_file(c->ix, r->sop_uid, size, hash))) return rc;
    c->s->rows_fixed++;
    log_warn("recover", "row updated to its replaced file sop=%s size=%lld hash=%s", r->sop_uid,
             (long long)size, hash);
  }
  return 0;
}

static int fsync_dir(const char *path)
{
  int fd = open(path, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return TP_EIO;
  int rc = fsync(fd) == 0 ? 0 : TP_EIO;
  close(fd);
  return rc;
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
    if ((double)sb.st_mtime + 1.0 < since) continue;
    c->s->files_checked++;
    char sop[80];
    size_t n = strlen(e->d_name);
    int ours = n > 4 && n - 4 < sizeof sop && strcmp(e->d_name + n - 4, ".dcm") == 0;
    if (ours) {
      memcpy(sop, e->d_name, n - 4);
      sop[n - 4] = 0;
      ours = uid_valid(sop);
    }
    struct idx_found f;
    int indexed = 0;
    if (ours && idx_find(c->ix, sop, &f) == 0) {
      if (snprintf(rel, sizeof rel, "dicom/%s/%s/%s", study, series, e->d_name) < (int)sizeof rel)
        indexed = strcmp(f.path, rel) == 0;
    }
    if (indexed) continue;
    if (snprintf(abs, sizeof abs, "%s/%s", dir, e->d_name) >= (int)sizeof abs) continue;
    if (unlink(abs) == 0) {
      removed++;
      c->s->orphans_removed++;
      log_warn("recover", "removed file without index row (never acknowledged) path=%s/%s/%s", study, series,
               e->d_name);
    }
  }
  closedir(d);
  if (removed) fsync_dir(dir);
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
  struct ctx c = {st, ix, out};
  memset(out, 0, sizeof *out);
  double newest = 0, since = 0;
  int rc = idx_newest(ix, &newest);
  if (rc == 0) since = newest - window_s;
  else if (rc != TP_ENOENT) return rc;
  /* only rows being replaced at the crash can disagree with their file: at most one per
   * association, so the most recent few thousand rows of the window are enough */
  if (rc == 0 && (rc = idx_each_since(ix, since, 4096, check_row, &c))) return rc;
  return scan(&c, since);
}
