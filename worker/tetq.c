/* tetq: quality stage placeholder until refinement lands: no change. */
#include "tetq.h"

#include <string.h>

#include "cdt.h"
#include "cdt_int.h"

int tetq_improve(struct cdt *c, const struct cdt_opts *o, struct tetq_stats *st, char *err,
                 size_t errlen)
{
  (void)c;
  (void)o;
  (void)err;
  (void)errlen;
  memset(st, 0, sizeof *st);
  return 0;
}
