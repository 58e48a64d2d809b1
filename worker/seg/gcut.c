/* gcut: not written yet (issue 19; being written in this session). */
#include "gcut.h"

#include <string.h>

#include "tp_err.h"

void gcut_params_default(struct gcut_params *p)
{
  memset(p, 0, sizeof *p);
}

int gcut_segment(const struct volume *img, const int seed[3], const struct gcut_params *p,
                 struct mask *out, struct gcut_stats *st, char *err, size_t errlen)
{
  (void)img; (void)seed; (void)p; (void)out; (void)st;
  return tp_fail(err, errlen, TP_EPROFILE, "method 'graphcut' is not built yet");
}
