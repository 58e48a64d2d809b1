/* sched: on-demand first, then the oldest (see sched.h). */
#include "sched.h"

static int before(const struct jobq_job *a, const struct jobq_job *b)
{
  if (a->cls != b->cls) return a->cls == JOBQ_ON_DEMAND;
  if (a->created_at != b->created_at) return a->created_at < b->created_at;
  return a->id < b->id;
}

int sched_pick(void *arg, const struct jobq_job *v, size_t n)
{
  (void)arg;
  if (!n) return -1;
  size_t best = 0;
  for (size_t i = 1; i < n; i++)
    if (before(&v[i], &v[best])) best = i;
  return (int)best;
}
