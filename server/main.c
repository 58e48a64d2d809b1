/* tetrapacsd: parses the configuration and runs the engine (srv.c). */
#include "cfg.h"
#include "log.h"
#include "srv.h"

#include <stdio.h>

int main(int argc, char **argv)
{
  static struct cfg cfg;
  char err[1024] = "";
  int rc = cfg_from_args(&cfg, argc, argv, err, sizeof err);
  if (rc == 1) return 0;
  if (rc) {
    log_error("main", "configuration error: %s", err);
    fputs(cfg_usage(), stderr);
    return 2;
  }
  return srv_run(&cfg);
}
