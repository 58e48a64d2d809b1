/* recover: start-up reconciliation of files and index after an unclean stop (kill -9, crash,
 * power loss), before the listener starts.
 *
 * The order in ingest.c (schema version 3), which is what a crash can interrupt:
 * - a NEW instance (no row for its SOP): the file is written without fsync, renamed to
 *   dicom/<study>/<series>/<sop>.dcm, then its fsync, its directory's fsync and the row commit run
 *   at the same time; Success when all three are done;
 * - a REPLACEMENT (duplicates=replace): the file is fsynced, renamed to the SOP's OTHER name
 *   (<sop>.r.dcm if the row names <sop>.dcm, else <sop>.dcm), its directory fsynced, then the row
 *   updated to it; Success; then the replaced file is removed. A replacement never takes the name
 *   of the file its row points at, so an acknowledged file is never overwritten;
 * - sync: filesystem: rename (a replacement to the other name as above), one syncfs, the row.
 * So the states after a crash, and what is done with each (only rows and files of the crash
 * window are examined: the most recent rows received within window_s of the newest row, files in
 * series directories modified since then; all files if the index is empty):
 * - a file in DATA/tmp: removed by store_open;
 * - a final file without a row (crash before the commit): never acknowledged, removed (orphan);
 * - a row without its file (the commit reached the disk, the name did not): never acknowledged,
 *   the row is removed;
 * - a row whose file differs from it (size or hash): only a new instance's file can be named
 *   before its data is durable, so this is a new instance whose data did not reach the disk
 *   (torn, zero-filled or short), never acknowledged: row and file are removed (rows_torn);
 * - a file under the SOP's other name than its row's (a replacement not acknowledged, or the
 *   file a committed replacement replaced, even if older than the window): removed; the row and
 *   the file it names stay as they are.
 * Hash kinds: a row of schema version 1 holds SHA-256 (64 hex digits), not XXH3-128; its file is
 * intact if it has the row's size and SHA-256 (computed here): the row is then given the file's
 * XXH3-128 (rows_upgraded, an info line, not a fix). No crash of version 3 leaves a SHA-256 row
 * that differs from its file (such rows are never written, nor their files renamed over): one
 * that differs is reported (rows_mismatch) and left alone.
 * An index opened at schema version 1 or 2 (idx_schema_from) was last written by a binary whose
 * replacement took the old name (fsynced first) before its row was updated: for that start a
 * row whose file differs is updated to the file (rows_fixed), as those versions did. */
#ifndef RECOVER_H
#define RECOVER_H

#include "idx.h"
#include "store.h"

struct recover_stats {
  long rows_checked, rows_fixed, rows_removed, rows_missing_file;
  long rows_torn;       /* new instances whose file's data did not survive: row and file removed */
  long rows_upgraded;   /* SHA-256 rows whose file is intact, given the file's XXH3-128 (not a fix) */
  long rows_mismatch;   /* files that differ from their row in a way no crash explains: reported only */
  long files_checked, orphans_removed;
};

int recover_run(struct store *st, struct idx *ix, double window_s, struct recover_stats *out);

#endif
