/* sched: the one decision of which queued job runs next. Every claim of the worker pool goes
 * through sched_pick, so that the prefetch scheduler (the call-peak model) replaces this one
 * function and nothing else. The order here is plain: on-demand jobs (a client is waiting)
 * before automatic ones, then the oldest first. */
#ifndef SCHED_H
#define SCHED_H

#include <stddef.h>

#include "jobq.h"

/* The index in v[0..n) of the job to start now, or -1 to start none. arg is unused (the
 * scheduler's state, later). Pure: no I/O. */
int sched_pick(void *arg, const struct jobq_job *v, size_t n);

#endif
