/* mrf: not written yet (issue 17; being written in this session). */
#include "mrf.h"

#include <string.h>

#include "tp_err.h"

void mrf_params_default(struct mrf_params *p)
{
  memset(p, 0, sizeof *p);
  p->k = 3;
}

int mrf_segment(const struct volume *img, const struct mask *domain, const struct mrf_params *p,
                struct mask *out, struct mrf_result *res, char *err, size_t errlen)
{
  (void)img; (void)domain; (void)p; (void)out; (void)res;
  return tp_fail(err, errlen, TP_EPROFILE, "method 'mrf' is not built yet");
}
