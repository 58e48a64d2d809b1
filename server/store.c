/* store: durable placement of instance files (see store.h).
 *
 * DESIGN. Durability of a new file needs three things on Linux file systems: the file's data
 * (fsync of the file), its name in the final directory (fsync of that directory after rename),
 * and the names of any directory created on the way (fsync of each new directory's parent).
 * Directory creation is serialised by one mutex so that a thread which finds a directory
 * already there knows its parent was fsynced by the thread that created it; the mutex covers
 * only mkdir calls, not the fsync of the file or the rename, so concurrent associations still
 * overlap their disk waits. The last STORE_KNOWN_DIRS series directories are remembered, so an
 * instance for one of them makes no mkdir calls (a directory removed behind the store's back is
 * created again when the rename into it fails).
 *
 * With `sync: filesystem` (opt-in; the default `sync: file` fsyncs the file and its directory,
 * ordered by ingest.c) the receiver (scp.cc through ingest_commit_unsynced) does not fsync each
 * file and directory: it writes the file, renames it into place and calls syncfs(2) once
 * (store_syncfs). syncfs writes back the data and inode of every dirty file and the dirty
 * directory blocks of the file system, waits for them, and has the file system flush the device
 * cache; on a journalling file
 * system (ext4 with a journal, XFS) that flush is the journal commit, which holds the renames.
 * On ext4 without a journal the directory blocks may be written after the flush (sync_filesystem
 * writes the block device's buffers last); the SQLite commit that follows issues its own flush
 * (WAL fsync) after they completed, and Success waits for it, so everything is on disk when the
 * instance is acknowledged; a crash between the two can leave a row whose file name was lost,
 * which recover.c removes (never acknowledged). The file's data and inode are on disk before the
 * row is written, so a row never points at incomplete bytes. One syncfs costs less CPU than the
 * fsyncs of the file and of its directory (each of which waits for several writes in turn and
 * flushes the device); the cost: syncfs also writes back whatever else is dirty on that file
 * system, so DATA should have a file system of its own (docs/ingest.md). The descriptor given to
 * syncfs is opened before the file is written, so that a write-back error of that file (or any
 * other since) is reported to this instance rather than to whoever synced first.
 *
 * A store_writer's file is anonymous while it is written (O_TMPFILE in DATA/tmp) and gets its
 * name under DATA/tmp (linkat through /proc/self/fd) only once complete. store_writer_seal does
 * not fsync (since schema version 3): ingest.c fsyncs a new instance's file after its rename,
 * beside the directory fsync and the row commit, and a replacement's before its rename (see
 * ingest.c DESIGN). On ext4 without a journal the fsync of a file whose directory entry is new
 * also writes that directory's blocks and inode (EXT4_STATE_NEWENTRY, ext4_sync_parent): after
 * the rename that is the series directory, which the directory fsync beside it needs anyway. A
 * broken association's partial file simply disappears when its descriptor is closed;
 * after a crash or power loss an anonymous file has no name to clean up (the file system frees
 * it: the orphan list of a journalled file system at mount, e2fsck without a journal). Where
 * O_TMPFILE or /proc is missing (probed at store_open), files are named from the start. An
 * anonymous file also spares the disk writes of a directory entry in DATA/tmp that needs no
 * durability. Write-back starts when the file is complete (writer_finish: one
 * sync_file_range(SYNC_FILE_RANGE_WRITE), which neither waits nor flushes): the data goes to the
 * disk while the header is parsed, the instance checked and renamed, so the fsync after the
 * rename mostly waits for the inode, the directory and the flush. It starts once, at the end:
 * starting it in pieces while the instance arrives splits the data into more disk writes. Writes
 * go through the page cache, not O_DIRECT: a direct write would wait for the device inside the
 * receive. (Measurements behind these choices: git log -- server/store.c, docs/benchmarks.md.) */
#include "store.h"

#include "tp_err.h"
#include "uid.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <openssl/evp.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

/* header-only: XXH3 is compiled into this file (libxxhash-dev's xxhash.h, no library to link) */
#define XXH_INLINE_ALL
#include <xxhash.h>

#define STORE_KNOWN_DIRS 16

struct store {
  char root[STORE_PATH_MAX];   /* DATA */
  char tmp[STORE_PATH_MAX];    /* DATA/tmp */
  pthread_mutex_t mkdir_mu;    /* serialises directory creation (see DESIGN) */
  atomic_ulong seq;            /* tmp name counter */
  int was_clean;               /* DATA/clean-shutdown existed at open */
  int anon_ok;                 /* O_TMPFILE + linkat through /proc/self/fd work in DATA/tmp */
  long pid;                    /* for tmp names (getpid is a system call each time) */
  /* series directories known to exist (created durably, or found), under mkdir_mu: an instance
   * for one of them skips the two mkdir calls; most recent first */
  char known[STORE_KNOWN_DIRS][2 * 64 + 2];
};

static void seterr(char *err, size_t errlen, const char *what, const char *path)
{
  if (err && errlen) snprintf(err, errlen, "%s %s: %s", what, path, strerror(errno));
}

int store_sync_dir_path(const char *path)
{
  int fd = open(path, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return TP_EIO;
  int rc = fsync(fd) == 0 ? 0 : TP_EIO;
  close(fd);
  return rc;
}

/* mkdir that is durable: when it creates the directory, the parent is fsynced. */
static int mkdir_durable(const char *path, const char *parent)
{
  if (mkdir(path, 0750) == 0) return store_sync_dir_path(parent);
  return errno == EEXIST ? 0 : TP_EIO;
}

static int empty_tmp(const char *dir, char *err, size_t errlen)
{
  DIR *d = opendir(dir);
  if (!d) { seterr(err, errlen, "opendir", dir); return TP_EIO; }
  struct dirent *e;
  char p[STORE_PATH_MAX];
  int rc = 0;
  while ((e = readdir(d))) {
    if (strcmp(e->d_name, ".") == 0 || strcmp(e->d_name, "..") == 0) continue;
    int m = snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
    if (m < 0 || (size_t)m >= sizeof p) continue;
    if (unlink(p) != 0 && errno != ENOENT) { seterr(err, errlen, "unlink", p); rc = TP_EIO; }
  }
  closedir(d);
  return rc;
}

/* Links the anonymous file fd (O_TMPFILE) at path. */
static int link_anon(int fd, const char *path)
{
  char self[64];
  snprintf(self, sizeof self, "/proc/self/fd/%d", fd);
  return linkat(AT_FDCWD, self, AT_FDCWD, path, AT_SYMLINK_FOLLOW) == 0 ? 0 : errno == ENOSPC ? TP_ENOSPC : TP_EIO;
}

/* Whether files can be written anonymously in DATA/tmp and named afterwards (O_TMPFILE needs
 * the file system's support, the link needs /proc): tried once at open. */
static int probe_anon(struct store *s)
{
  int fd = open(s->tmp, O_TMPFILE | O_WRONLY | O_CLOEXEC, 0640);
  if (fd < 0) return 0;
  char p[STORE_PATH_MAX];
  int ok = store_tmp_path(s, p, sizeof p) == 0 && link_anon(fd, p) == 0;
  if (ok) unlink(p);
  close(fd);
  return ok;
}

int store_open(const char *data_dir, struct store **out, char *err, size_t errlen)
{
  *out = NULL;
  struct store *s = calloc(1, sizeof *s);
  if (!s) return TP_ENOMEM;
  int rc = TP_EIO;
  pthread_mutex_init(&s->mkdir_mu, NULL);
  s->pid = (long)getpid();
  if (strlen(data_dir) + 64 >= sizeof s->root) { rc = TP_EPATH; goto fail; }
  snprintf(s->root, sizeof s->root, "%s", data_dir);
  snprintf(s->tmp, sizeof s->tmp, "%s/tmp", data_dir);
  char dicom[STORE_PATH_MAX];
  snprintf(dicom, sizeof dicom, "%s/dicom", data_dir);
  if (mkdir(s->root, 0750) != 0 && errno != EEXIST) { seterr(err, errlen, "mkdir", s->root); goto fail; }
  if (mkdir(s->tmp, 0750) != 0 && errno != EEXIST) { seterr(err, errlen, "mkdir", s->tmp); goto fail; }
  if (mkdir(dicom, 0750) != 0 && errno != EEXIST) { seterr(err, errlen, "mkdir", dicom); goto fail; }
  if ((rc = empty_tmp(s->tmp, err, errlen))) goto fail;
  char marker[STORE_PATH_MAX];
  if (snprintf(marker, sizeof marker, "%s/clean-shutdown", data_dir) >= (int)sizeof marker) { rc = TP_EPATH; goto fail; }
  s->was_clean = unlink(marker) == 0;
  s->anon_ok = probe_anon(s);
  if (store_sync_dir_path(s->root) || store_sync_dir_path(s->tmp)) {
    seterr(err, errlen, "fsync", s->root);
    rc = TP_EIO;
    goto fail;
  }
  *out = s;
  return 0;
fail:
  store_free(s);
  return rc;
}

void store_free(struct store *s)
{
  if (!s) return;
  pthread_mutex_destroy(&s->mkdir_mu);
  free(s);
}

const char *store_root(const struct store *s) { return s->root; }

int store_tmp_path(struct store *s, char *buf, size_t n)
{
  unsigned long k = atomic_fetch_add(&s->seq, 1);
  int m = snprintf(buf, n, "%s/%ld-%lu.part", s->tmp, s->pid, k);
  return (m < 0 || (size_t)m >= n) ? TP_EPATH : 0;
}

int store_rel_path(const char *study, const char *series, const char *sop, char *buf, size_t n)
{
  int rc;
  if ((rc = uid_check(study)) || (rc = uid_check(series)) || (rc = uid_check(sop))) return rc;
  int m = snprintf(buf, n, "dicom/%s/%s/%s.dcm", study, series, sop);
  return (m < 0 || (size_t)m >= n) ? TP_EPATH : 0;
}

int store_abs_path(const struct store *s, const char *rel, char *buf, size_t n)
{
  int m = snprintf(buf, n, "%s/%s", s->root, rel);
  return (m < 0 || (size_t)m >= n) ? TP_EPATH : 0;
}

/* The canonical (big-endian) form of an XXH3-128 digest in hex, as `xxhsum -H2` prints it. */
static void hash_hex(XXH128_hash_t h, char hash[STORE_HASH_HEX])
{
  XXH128_canonical_t c;
  XXH128_canonicalFromHash(&c, h);
  static const char hx[] = "0123456789abcdef";
  for (int i = 0; i < 16; i++) {
    hash[2 * i] = hx[c.digest[i] >> 4];
    hash[2 * i + 1] = hx[c.digest[i] & 15];
  }
  hash[32] = 0;
}

static int hash_fd(int fd, int64_t *size, char hash[STORE_HASH_HEX])
{
  int rc = TP_EIO;
  XXH3_state_t *md = XXH3_createState();
  unsigned char *buf = malloc(1 << 17);
  if (!md || !buf) { rc = TP_ENOMEM; goto fail; }
  if (XXH3_128bits_reset(md) != XXH_OK) goto fail;
  int64_t total = 0;
  for (;;) {
    ssize_t r = read(fd, buf, 1 << 17);
    if (r < 0) { if (errno == EINTR) continue; goto fail; }
    if (r == 0) break;
    if (XXH3_128bits_update(md, buf, (size_t)r) != XXH_OK) goto fail;
    total += r;
  }
  hash_hex(XXH3_128bits_digest(md), hash);
  *size = total;
  rc = 0;
fail:
  XXH3_freeState(md);
  free(buf);
  return rc;
}

/* Reads up to n bytes (fewer only at the end of the file). */
static ssize_t read_full(int fd, unsigned char *p, size_t n)
{
  size_t got = 0;
  while (got < n) {
    ssize_t r = read(fd, p + got, n - got);
    if (r < 0) { if (errno == EINTR) continue; return -1; }
    if (r == 0) break;
    got += (size_t)r;
  }
  return (ssize_t)got;
}

int store_same_content(const char *a, const char *b)
{
  int fa = -1, fb = -1, rc = TP_EIO;
  unsigned char *ba = malloc(2u << 17), *bb = ba ? ba + (1 << 17) : NULL;
  if (!ba) return TP_ENOMEM;
  fa = open(a, O_RDONLY | O_CLOEXEC);
  fb = open(b, O_RDONLY | O_CLOEXEC);
  struct stat sa, sb;
  if (fa < 0 || fb < 0 || fstat(fa, &sa) != 0 || fstat(fb, &sb) != 0) goto fail;
  rc = 0;
  if (sa.st_size != sb.st_size) goto fail;
  for (;;) {
    ssize_t ra = read_full(fa, ba, 1 << 17), rb = read_full(fb, bb, 1 << 17);
    if (ra < 0 || rb < 0) { rc = TP_EIO; goto fail; }
    if (ra != rb || memcmp(ba, bb, (size_t)ra) != 0) goto fail;  /* different (rc 0) */
    if (ra == 0) { rc = 1; goto fail; }
  }
fail:
  if (fa >= 0) close(fa);
  if (fb >= 0) close(fb);
  free(ba);
  return rc;
}

int store_hash_file_v1(const char *path, char hex[STORE_HASH_HEX])
{
  int fd = open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return TP_EIO;
  int rc = TP_EIO;
  unsigned char buf[1 << 16], md[32];
  unsigned mdlen = 0;
  EVP_MD_CTX *m = EVP_MD_CTX_new();
  if (!m || EVP_DigestInit_ex(m, EVP_sha256(), NULL) != 1) goto fail;
  for (;;) {
    ssize_t k = read(fd, buf, sizeof buf);
    if (k < 0) { if (errno == EINTR) continue; goto fail; }
    if (k == 0) break;
    if (EVP_DigestUpdate(m, buf, (size_t)k) != 1) goto fail;
  }
  if (EVP_DigestFinal_ex(m, md, &mdlen) != 1 || mdlen != 32) goto fail;
  for (int i = 0; i < 32; i++) snprintf(hex + 2 * i, 3, "%02x", md[i]);
  rc = 0;
fail:
  EVP_MD_CTX_free(m);
  close(fd);
  return rc;
}

int store_hash_file(const char *path, int64_t *size, char hash[STORE_HASH_HEX])
{
  int fd = open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return errno == ENOENT ? TP_ENOENT : TP_EIO;
  int rc = hash_fd(fd, size, hash);
  close(fd);
  return rc;
}

int store_seal(const char *path, int64_t *size, char hash[STORE_HASH_HEX], char *err, size_t errlen)
{
  int fd = open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) { seterr(err, errlen, "open", path); return TP_EIO; }
  int rc = hash_fd(fd, size, hash);
  if (rc) seterr(err, errlen, "read", path);
  else if (fsync(fd) != 0) { seterr(err, errlen, "fsync", path); rc = TP_EIO; }
  close(fd);
  return rc;
}

#define WRITER_BUF (64 * 1024)

struct store_writer {
  int fd;
  int anon;                /* fd is an O_TMPFILE, linked at w->path only when complete */
  int sfd;                 /* DATA, opened before the file (store_writer_close, store_syncfs) */
  int err;                 /* first error (TP_E*), sticky */
  int64_t size;
  XXH3_state_t *md;
  size_t used;
  char path[STORE_PATH_MAX];
  unsigned char buf[WRITER_BUF];
};

int store_writer_open(struct store *s, int need_sync_fd, struct store_writer **out, char *path, size_t n)
{
  *out = NULL;
  struct store_writer *w = malloc(sizeof *w);
  if (!w) return TP_ENOMEM;
  w->fd = -1;
  w->sfd = -1;
  w->err = 0;
  w->size = 0;
  w->used = 0;
  w->md = XXH3_createState();
  int rc = TP_EIO;
  if (!w->md || XXH3_128bits_reset(w->md) != XXH_OK) goto fail;
  if ((rc = store_tmp_path(s, w->path, sizeof w->path))) goto fail;
  if (snprintf(path, n, "%s", w->path) >= (int)n) { rc = TP_EPATH; goto fail; }
  /* opened first: syncfs through it reports every write-back error from now on, this file's too */
  if (need_sync_fd && (w->sfd = open(s->root, O_RDONLY | O_DIRECTORY | O_CLOEXEC)) < 0) { rc = TP_EIO; goto fail; }
  /* anonymous while it is written (named under DATA/tmp once complete, see DESIGN); else named
   * from the start */
  w->anon = s->anon_ok;
  if (w->anon && (w->fd = open(s->tmp, O_TMPFILE | O_WRONLY | O_CLOEXEC, 0640)) < 0 && errno != ENOSPC) w->anon = 0;
  if (w->fd < 0 && !w->anon) w->fd = open(w->path, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0640);
  if (w->fd < 0) { rc = errno == ENOSPC ? TP_ENOSPC : TP_EIO; goto fail; }
  *out = w;
  return 0;
fail:
  if (w->sfd >= 0) close(w->sfd);
  XXH3_freeState(w->md);
  free(w);
  return rc;
}

/* Writes len bytes at the end of the file. */
static int writer_put(struct store_writer *w, const unsigned char *p, size_t len)
{
  while (len) {
    ssize_t k = write(w->fd, p, len);
    if (k < 0) {
      if (errno == EINTR) continue;
      return w->err = errno == ENOSPC ? TP_ENOSPC : TP_EIO;
    }
    p += k;
    len -= (size_t)k;
  }
  return 0;
}

static int writer_flush(struct store_writer *w)
{
  int rc = writer_put(w, w->buf, w->used);
  w->used = 0;
  return rc;
}

int store_writer_write(struct store_writer *w, const void *buf, size_t len)
{
  if (w->err) return w->err;
  if (XXH3_128bits_update(w->md, buf, len) != XXH_OK) return w->err = TP_EINTERNAL;
  w->size += (int64_t)len;
  const unsigned char *p = buf;
  /* large pieces (received PDVs) go straight to the file, after what is buffered, without a
   * copy into the buffer */
  int big = len >= WRITER_BUF / 2;
  if ((big || w->used + len > WRITER_BUF) && w->used && writer_flush(w)) return w->err;
  if (big) return writer_put(w, p, len);
  memcpy(w->buf + w->used, p, len);
  w->used += len;
  return 0;
}

/* Flushes the buffer, starts the file's write-back (see DESIGN), names the file, closes it. */
static int writer_finish(struct store_writer *w, int64_t *size, char hash[STORE_HASH_HEX], char *err, size_t errlen)
{
  int rc = w->err ? w->err : writer_flush(w);
  /* only starts writing (no wait, no flush): the fsync that makes the file durable later finds
   * its pages written or under way. An error here (write-back could not be started) refuses
   * the instance like a failed write. */
  if (!rc && sync_file_range(w->fd, 0, 0, SYNC_FILE_RANGE_WRITE) != 0)
    rc = errno == ENOSPC ? TP_ENOSPC : errno == ESPIPE || errno == EINVAL ? 0 : TP_EIO;
  /* the name comes after the data: a new directory entry makes ext4 without a journal fsync the
   * parent directory too (EXT4_STATE_NEWENTRY), two more synchronous writes that DATA/tmp's
   * entry does not need */
  if (!rc && w->anon) rc = link_anon(w->fd, w->path);
  if (close(w->fd) != 0 && !rc) rc = TP_EIO;
  w->fd = -1;
  if (rc) {
    if (err && errlen) snprintf(err, errlen, "writing %s: %s", w->path, tp_strerror(rc));
    unlink(w->path);
  } else {
    hash_hex(XXH3_128bits_digest(w->md), hash);
    *size = w->size;
  }
  XXH3_freeState(w->md);
  w->md = NULL;
  return rc;
}

int store_writer_seal(struct store_writer *w, int64_t *size, char hash[STORE_HASH_HEX], char *err, size_t errlen)
{
  /* no fsync here: ingest decides when (before the rename for a replacement, after it and beside
   * the row commit for a new instance; see ingest.c) */
  int rc = writer_finish(w, size, hash, err, errlen);
  if (w->sfd >= 0) close(w->sfd);
  free(w);
  return rc;
}

int store_writer_close(struct store_writer *w, int64_t *size, char hash[STORE_HASH_HEX], int *sync_fd, char *err,
                       size_t errlen)
{
  int rc = w->sfd >= 0 ? 0 : TP_EINTERNAL;  /* opened without need_sync_fd */
  if (rc) {
    if (err && errlen) snprintf(err, errlen, "store_writer_close on a writer without a sync descriptor");
    store_writer_abort(w);
    *sync_fd = -1;
    return rc;
  }
  rc = writer_finish(w, size, hash, err, errlen);
  if (rc) close(w->sfd);
  *sync_fd = rc ? -1 : w->sfd;
  free(w);
  return rc;
}

int store_syncfs(int sync_fd, char *err, size_t errlen)
{
  int rc = syncfs(sync_fd) == 0 ? 0 : TP_EIO;
  if (rc && err && errlen) snprintf(err, errlen, "syncfs: %s", strerror(errno));
  close(sync_fd);
  return rc;
}

void store_sync_drop(int sync_fd)
{
  if (sync_fd >= 0) close(sync_fd);
}

void store_writer_abort(struct store_writer *w)
{
  if (!w) return;
  if (w->fd >= 0) close(w->fd);
  if (w->sfd >= 0) close(w->sfd);
  unlink(w->path);
  XXH3_freeState(w->md);
  free(w);
}

int store_place(struct store *s, const char *tmp, const char *rel, char *err, size_t errlen)
{
  int rc = store_rename_in(s, tmp, rel, err, errlen);
  return rc ? rc : store_sync_dir(s, rel, err, errlen);
}

int store_sync_dir(struct store *s, const char *rel, char *err, size_t errlen)
{
  char series[STORE_PATH_MAX];
  if (store_abs_path(s, rel, series, sizeof series)) return TP_EPATH;
  char *slash = strrchr(series, '/');
  if (!slash) return TP_EPATH;
  *slash = 0;
  if (store_sync_dir_path(series) != 0) { seterr(err, errlen, "fsync", series); return TP_EIO; }
  return 0;
}

/* Whether "study/series" is a known directory (moved to the front if so). Under mkdir_mu. */
static int known_dir(struct store *s, const char *key)
{
  for (int i = 0; i < STORE_KNOWN_DIRS; i++) {
    if (strcmp(s->known[i], key) != 0) continue;
    char k[sizeof s->known[0]];
    memcpy(k, s->known[i], sizeof k);
    memmove(s->known[1], s->known[0], (size_t)i * sizeof s->known[0]);
    memcpy(s->known[0], k, sizeof k);
    return 1;
  }
  return 0;
}

static void add_known(struct store *s, const char *key)
{
  if (strlen(key) >= sizeof s->known[0]) return;
  memmove(s->known[1], s->known[0], (STORE_KNOWN_DIRS - 1) * sizeof s->known[0]);
  snprintf(s->known[0], sizeof s->known[0], "%s", key);
}

int store_rename_in(struct store *s, const char *tmp, const char *rel, char *err, size_t errlen)
{
  char final[STORE_PATH_MAX], series[STORE_PATH_MAX], study[STORE_PATH_MAX], dicom[STORE_PATH_MAX];
  if (strncmp(rel, "dicom/", 6) != 0 || strstr(rel, "..")) return TP_EPATH;
  if (store_abs_path(s, rel, final, sizeof final)) return TP_EPATH;
  snprintf(series, sizeof series, "%s", final);
  char *slash = strrchr(series, '/');
  if (!slash) return TP_EPATH;
  *slash = 0;
  snprintf(study, sizeof study, "%s", series);
  slash = strrchr(study, '/');
  if (!slash) return TP_EPATH;
  *slash = 0;
  int m = snprintf(dicom, sizeof dicom, "%s/dicom", s->root);
  if (m < 0 || (size_t)m >= sizeof dicom) return TP_EPATH;
  const char *key = series + (size_t)m + 1;  /* "study/series" */
  for (int attempt = 0;; attempt++) {
    int rc = 0;
    pthread_mutex_lock(&s->mkdir_mu);
    if (attempt || !known_dir(s, key)) {
      rc = mkdir_durable(study, dicom);
      if (!rc) rc = mkdir_durable(series, study);
      if (!rc) add_known(s, key);
    }
    pthread_mutex_unlock(&s->mkdir_mu);
    if (rc) { seterr(err, errlen, "mkdir", series); return rc; }
    if (rename(tmp, final) == 0) return 0;
    /* a known directory that someone removed: create it again, once */
    if (errno != ENOENT || attempt) { seterr(err, errlen, "rename to", final); return TP_EIO; }
    struct stat sb;
    if (stat(tmp, &sb) != 0) { seterr(err, errlen, "rename from", tmp); return TP_EIO; }
  }
}

int store_rel_path_alt(const char *study, const char *series, const char *sop, char *buf, size_t n)
{
  int rc;
  if ((rc = uid_check(study)) || (rc = uid_check(series)) || (rc = uid_check(sop))) return rc;
  int m = snprintf(buf, n, "dicom/%s/%s/%s.r.dcm", study, series, sop);
  return (m < 0 || (size_t)m >= n) ? TP_EPATH : 0;
}

int store_sop_of_name(const char *name, char *sop, size_t n)
{
  size_t len = strlen(name);
  if (len <= 4 || strcmp(name + len - 4, ".dcm") != 0) return TP_EPATH;
  len -= 4;
  if (len > 2 && strncmp(name + len - 2, ".r", 2) == 0) len -= 2;
  if (len == 0 || len >= n) return TP_EPATH;
  memcpy(sop, name, len);
  sop[len] = 0;
  return uid_valid(sop) ? 0 : TP_EUID;
}

int store_sync_file(const char *path, char *err, size_t errlen)
{
  int fd = open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) { seterr(err, errlen, "open", path); return TP_EIO; }
  int rc = fsync(fd) == 0 ? 0 : (errno == ENOSPC ? TP_ENOSPC : TP_EIO);
  if (rc) seterr(err, errlen, "fsync", path);
  close(fd);
  return rc;
}

int store_discard(const char *path)
{
  return (unlink(path) == 0 || errno == ENOENT) ? 0 : TP_EIO;
}

int store_free_mb(const struct store *s, int64_t *mb)
{
  struct statvfs v;
  if (statvfs(s->root, &v) != 0) return TP_EIO;
  *mb = (int64_t)((unsigned long long)v.f_bavail * v.f_frsize / (1024ull * 1024ull));
  return 0;
}

int store_was_clean(const struct store *s) { return s->was_clean; }

int store_mark_clean(struct store *s)
{
  char marker[STORE_PATH_MAX];
  if (snprintf(marker, sizeof marker, "%s/clean-shutdown", s->root) >= (int)sizeof marker) return TP_EPATH;
  int fd = open(marker, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0640);
  if (fd < 0) return TP_EIO;
  int rc = fsync(fd) == 0 ? 0 : TP_EIO;
  close(fd);
  if (!rc) rc = store_sync_dir_path(s->root);
  return rc;
}

int store_tmp_count(const struct store *s)
{
  DIR *d = opendir(s->tmp);
  if (!d) return TP_EIO;
  int n = 0;
  struct dirent *e;
  while ((e = readdir(d)))
    if (strcmp(e->d_name, ".") && strcmp(e->d_name, "..")) n++;
  closedir(d);
  return n;
}
