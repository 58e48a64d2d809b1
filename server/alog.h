/* alog: the access log's batching, off the request path (every HTTP request is one row, see
 * http.h; the scheduler counts the mask and mesh rows as calls). Request threads append rows to an
 * in-memory queue under a mutex (never touching the database); one flusher thread writes them
 * with jobq_log_access in batches, every second or as soon as ALOG_BATCH rows wait (every request
 * is a row: at 5,000 requests/s that is about five transactions a second). At stop the rest
 * is written. A queue that the database cannot keep up with is bounded: rows beyond
 * ALOG_QUEUE_MAX are dropped and counted (a warning says how many). */
#ifndef ALOG_H
#define ALOG_H

#include <stddef.h>

#include "jobq.h"

#define ALOG_BATCH 1024         /* rows per transaction; as many waiting flush before the second is over */
#define ALOG_QUEUE_MAX 65536    /* rows kept waiting at most */

struct alog;

/* Starts the flusher writing to q (borrowed; must outlive alog_stop). */
int alog_start(struct jobq *q, struct alog **out);
/* Queues one row (copied). Never blocks on the database; safe from any thread. NULL a is a no-op. */
void alog_add(struct alog *a, const struct jobq_access *row);
/* Writes what is queued, stops the flusher and frees a. NULL is a no-op. */
void alog_stop(struct alog *a);
/* Rows written and dropped so far (tests). */
void alog_counts(struct alog *a, size_t *written, size_t *dropped);

#endif
