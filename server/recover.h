/* recover: start-up reconciliation of files and index after an unclean stop (kill -9, crash,
 * power loss), before the listener starts.
 *
 * What a crash can leave, given the order in ingest (file fsynced, renamed, then the directory
 * fsync and the row commit at the same time, then Success):
 * - a file in DATA/tmp: removed by store_open;
 * - a final file without a row (crash before the commit): never acknowledged, so it is removed
 *   here (an "orphan");
 * - a row without its file (the commit reached the disk, the directory entry did not): never
 *   acknowledged either, so the row is removed;
 * - with duplicates=replace, a final file newer than its row (crash between the rename over the
 *   old file and the row update): the file is complete (it was fsynced before the rename), so the
 *   row's size and hash are set to the file's.
 * Only files and rows of the crash window are examined: the most recent rows received within
 * window_s of the newest row, files in series directories modified since then (all files if the
 * index is empty). */
#ifndef RECOVER_H
#define RECOVER_H

#include "idx.h"
#include "store.h"

struct recover_stats {
  long rows_checked, rows_fixed, rows_removed, rows_missing_file;
  long files_checked, orphans_removed;
};

int recover_run(struct store *st, struct idx *ix, double window_s, struct recover_stats *out);

#endif
