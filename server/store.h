/* store: the instance files of the data directory.
 *
 *   DATA/tmp/                              partial files; emptied by store_open
 *   DATA/dicom/<study>/<series>/<sop>.dcm  instances as received
 *
 * An instance is written to a fresh path under DATA/tmp (store_tmp_path), sealed (store_seal:
 * content hash of the bytes on disk, fsync), then placed (store_place: directories created and their
 * parents fsynced, rename(2) into place, the series directory fsynced). After store_place returns
 * 0 the file survives a crash or power loss. The receiver's store_writer_seal does not fsync:
 * ingest.c orders the fsyncs (a new instance's file may be named and indexed before its data is
 * durable; recover.c removes such a row and file if the data did not survive). Another path
 * (sync: filesystem): store_writer_close (no fsync), rename
 * (store_rename_in), then one store_syncfs for data, inode and name (see store.c). Paths are built
 * only from UIDs that pass uid_check. A store_writer's file has no name while it is written
 * (O_TMPFILE, where the file system has it) and gets its DATA/tmp path once complete (sealed or
 * closed), so a broken transfer leaves nothing behind. Thread-safe.
 *
 * The content hash is XXH3-128 (xxHash 0.8), 32 lowercase hex digits in its canonical big-endian
 * form (what `xxhsum -H2` prints). It is not cryptographic: it only says "certainly different"
 * (different hashes) or "probably the same"; a duplicate is treated as identical only after
 * store_same_content has compared the two files byte for byte, so a crafted collision cannot
 * make a different instance pass for a stored one. Indexes written before schema version 2 hold
 * SHA-256 (64 hex digits) in their old rows; the length tells them apart. */
#ifndef STORE_H
#define STORE_H

#include <stddef.h>
#include <stdint.h>

#define STORE_HASH_HEX 65    /* a hash in hex plus NUL: XXH3-128 (32 digits); old rows SHA-256 (64) */
#define STORE_PATH_MAX 4096

struct store;

/* Creates DATA, DATA/tmp and DATA/dicom if needed and removes every file in DATA/tmp.
 * *out is freed with store_free. */
int store_open(const char *data_dir, struct store **out, char *err, size_t errlen);
void store_free(struct store *s);  /* NULL is a no-op */
/* The data directory as given to store_open (borrowed). */
const char *store_root(const struct store *s);
/* A new unique absolute path under DATA/tmp into buf (nothing is created). */
int store_tmp_path(struct store *s, char *buf, size_t n);
/* "dicom/<study>/<series>/<sop>.dcm" into buf; TP_EUID/TP_EMISSING if a UID is invalid. */
int store_rel_path(const char *study, const char *series, const char *sop, char *buf, size_t n);
/* DATA/rel into buf. */
int store_abs_path(const struct store *s, const char *rel, char *buf, size_t n);
/* Reads the file back for its size and content hash (hex) and fsyncs it. */
int store_seal(const char *path, int64_t *size, char hash[STORE_HASH_HEX], char *err, size_t errlen);
/* Content hash (hex) and size of a file, without fsync. */
int store_hash_file(const char *path, int64_t *size, char hash[STORE_HASH_HEX]);
/* The content hash of indexes before schema version 2 (SHA-256, 64 hex digits) of a file, for
 * recovery's check of such old rows; 0 or TP_EIO. */
int store_hash_file_v1(const char *path, char hex[STORE_HASH_HEX]);
/* 1 if the two files hold the same bytes, 0 if not, TP_EIO if either cannot be read. */
int store_same_content(const char *a, const char *b);
/* A file being written under DATA/tmp, hashed as it is written (so that sealing needs no
 * second read). Not thread-safe; one writer per thread. */
struct store_writer;
/* Creates a new file under DATA/tmp; the path it will have once sealed or closed goes to path
 * (n bytes; until then the file may be anonymous). need_sync_fd: the file will be finished by
 * store_writer_close (its descriptor of DATA for syncfs is opened now, before the file); 0 for
 * store_writer_seal. */
int store_writer_open(struct store *s, int need_sync_fd, struct store_writer **out, char *path, size_t n);
/* Appends len bytes (buffered). TP_ENOSPC if the disk is full, TP_EIO on other errors. */
int store_writer_write(struct store_writer *w, const void *buf, size_t len);
/* Flushes and closes the file (named under DATA/tmp at the path store_writer_open gave); its size
 * and content hash (hex) go to size and hash. Frees w. On error the file is removed. The file is
 * NOT fsynced: its durability is the caller's (store_sync_file; ingest does it before the rename
 * for a replacement, after it and beside the row commit for a new instance). */
int store_writer_seal(struct store_writer *w, int64_t *size, char hash[STORE_HASH_HEX], char *err, size_t errlen);
/* store_writer_seal without the fsync: flushes and closes the file (size and hash as above)
 * and hands over in *sync_fd a descriptor of DATA that was opened before the file was written,
 * for store_syncfs once the file is in place. Frees w; on error the file is removed and no
 * descriptor is returned (*sync_fd = -1). */
int store_writer_close(struct store_writer *w, int64_t *size, char hash[STORE_HASH_HEX], int *sync_fd, char *err,
                       size_t errlen);
/* syncfs(2) of the data file system through sync_fd (from store_writer_close), then closes it.
 * Returns 0 once the data and inode of every file written, and every rename and mkdir done,
 * before the call have been written and the device's cache flushed by the file system (see
 * DESIGN for what a following SQLite commit adds on ext4 without a journal); TP_EIO if writing
 * back failed anywhere on the file system since sync_fd was opened. */
int store_syncfs(int sync_fd, char *err, size_t errlen);
/* Closes a descriptor from store_writer_close without syncing (the instance was refused). -1 is a no-op. */
void store_sync_drop(int sync_fd);
/* Closes and removes the file, frees w. NULL is a no-op. */
void store_writer_abort(struct store_writer *w);
/* Moves a sealed tmp file to DATA/rel durably (see above). Replaces an existing file atomically. */
int store_place(struct store *s, const char *tmp, const char *rel, char *err, size_t errlen);
/* store_place in two steps, for callers that overlap the directory fsync with other work:
 * store_rename_in creates the directories (durably) and renames; store_sync_dir fsyncs the
 * series directory, after which the name is durable. */
int store_rename_in(struct store *s, const char *tmp, const char *rel, char *err, size_t errlen);
int store_sync_dir(struct store *s, const char *rel, char *err, size_t errlen);
/* "dicom/<study>/<series>/<sop>.r.dcm": the other name of an instance, for a replacement, which
 * never takes the name of the file it replaces (see ingest.c); TP_EUID/TP_EMISSING as above. */
int store_rel_path_alt(const char *study, const char *series, const char *sop, char *buf, size_t n);
/* The SOP Instance UID of a final file's name ("<sop>.dcm" or "<sop>.r.dcm") into sop (n bytes);
 * TP_EPATH/TP_EUID if the name is not one of ours. */
int store_sop_of_name(const char *name, char *sop, size_t n);
/* fsync of an existing file by path (its data and inode durable on return). */
int store_sync_file(const char *path, char *err, size_t errlen);
/* fsync of a directory by path (its entries durable on return): 0 or TP_EIO. */
int store_sync_dir_path(const char *path);
/* Removes a file (tmp or placed); 0 if it is gone. */
int store_discard(const char *path);
/* Free space of the file system holding DATA, in MiB (for the min_free_mb rule). */
int store_free_mb(const struct store *s, int64_t *mb);
/* 1 if the previous run stopped cleanly (store_mark_clean), read by store_open, which removes
 * the marker so that a crash of this run is detected by the next one. */
int store_was_clean(const struct store *s);
/* Writes the clean-stop marker DATA/clean-shutdown (durably); call after the index is closed. */
int store_mark_clean(struct store *s);
/* Number of entries left in DATA/tmp (tests and diagnostics). */
int store_tmp_count(const struct store *s);

#endif
