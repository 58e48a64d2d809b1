/* idx_sqlite: the SQLite backend of idx (WAL, group commit; the writer at synchronous=NORMAL,
 * each commit's WAL flushed by a syncer thread before its writers are answered: see the DESIGN
 * of idx_sqlite.c).
 * The schema (schema.sql, embedded) is applied at open when PRAGMA user_version is older. */
#ifndef IDX_SQLITE_H
#define IDX_SQLITE_H

#include <stddef.h>

#include "idx.h"

/* Opens or creates the index file; *out is closed with idx_close. TP_EDB with detail in err
 * if the file is not a usable index (or is of a newer schema version than this build). */
int idx_sqlite_open(const char *path, struct idx **out, char *err, size_t errlen);

/* Number of transactions committed so far (tests check that writes were grouped). */
long idx_sqlite_commits(const struct idx *ix);

/* Number of WAL flushes done by the syncer so far. */
long idx_sqlite_wal_syncs(struct idx *ix);

/* Tests: the syncer calls hook(arg, wal_fd) instead of fdatasync(wal_fd) (0 = flushed, or a
 * negative TP_E* code, which is sticky); NULL restores fdatasync. wal_fd is borrowed. */
void idx_sqlite_set_sync_hook(struct idx *ix, int (*hook)(void *arg, int wal_fd), void *arg);

#endif
