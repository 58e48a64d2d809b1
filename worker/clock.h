/* clock: the monotonic wall clock the worker's stages use for the timings in their reports.
 * Header only: one small inline function, so stages stay free of I/O and of each other. */
#ifndef CLOCK_H
#define CLOCK_H

#include <time.h>

/* Seconds on CLOCK_MONOTONIC (differences only are meaningful). */
static inline double clock_now(void)
{
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

#endif
