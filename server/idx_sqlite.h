/* idx_sqlite: the SQLite backend of idx (WAL, synchronous=FULL, group commit).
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

#endif
