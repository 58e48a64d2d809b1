/* tpool: the worker's threads, one module for every stage that runs in parallel (DICOM decoding
 * in series.c, smoothing in gauss.c, the level sets in lbf.c, seg.c's slab loops): a fork-join
 * over a fixed partition (tpool_run), a loop over independent items with the error of the lowest
 * failing index (tpool_for), and the thread counts.
 *
 * Thread counts: a stage's explicit count comes first (the options' `threads`, which pipe.c hands
 * to every stage, and `segment --threads`; a job from tetrapacsd always carries one); without one,
 * $TP_WORKER_THREADS (a cap for offline commands, set by whoever runs them) applies to every stage; without it, the compute stages take $TP_THREADS or the
 * online CPUs (tpool_default_threads) and the decoding takes the CPUs the load leaves idle
 * (tpool_idle_threads). Threads are started for each call and joined before it returns: the
 * stages' calls are few and long, and no thread outlives its stage. */
#ifndef TPOOL_H
#define TPOOL_H

#include <stddef.h>

#define TPOOL_MAX 64     /* threads of one tpool_run */
#define TPOOL_DEFAULT_MAX 8 /* the defaults' cap */

/* Compute stages' default: $TP_WORKER_THREADS, else $TP_THREADS, else the online CPUs; at most
 * TPOOL_DEFAULT_MAX. Read once. */
int tpool_default_threads(void);

/* Decoding's default: $TP_WORKER_THREADS, else the online CPUs left idle by the load (at least
 * 1); at most TPOOL_DEFAULT_MAX. Read at each call (the load changes). */
int tpool_idle_threads(void);

/* Runs fn(arg, t, nthreads) for t = 0..nthreads-1 on nthreads threads (t = 0 on the caller's);
 * nthreads <= 0 means tpool_default_threads(), at most TPOOL_MAX. If a thread cannot be started
 * the whole partition runs on the caller's thread instead. Returns 0. */
int tpool_run(int nthreads, void (*fn)(void *arg, int t, int nt), void *arg);

/* Runs fn(ctx, i, why, whylen) for i = 0..n-1 on up to nthreads threads (at most n), each taking
 * the next index; fn returns 0 or a TP_E* code and may write a reason into why. After a failure
 * no index above it is started. Returns 0, or the code of the lowest failing index with its
 * reason in err. */
int tpool_for(int n, int nthreads, int (*fn)(void *ctx, int i, char *why, size_t whylen),
              void *ctx, char *err, size_t errlen);

#endif
