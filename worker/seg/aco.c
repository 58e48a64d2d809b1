/* aco: not written yet (issue 19; being written in this session). */
#include "aco.h"

#include <string.h>

#include "tp_err.h"

void aco_params_default(struct aco_params *p)
{
  memset(p, 0, sizeof *p);
  p->k = 3;
  p->seed = 1;
}

int aco_segment(const struct volume *img, const struct mask *domain, const struct aco_params *p,
                struct mask *out, struct aco_result *res, char *err, size_t errlen)
{
  (void)img; (void)domain; (void)p; (void)out; (void)res;
  return tp_fail(err, errlen, TP_EPROFILE, "method 'aco' is not built yet");
}
