/* srv: the tetrapacsd engine. Opens the data directory, the index, the HTTP API and the DICOM
 * listener, runs the libuv loop on the calling (main) thread for signals and the stable-series
 * sweep, and on SIGTERM/SIGINT shuts everything down in order. */
#ifndef SRV_H
#define SRV_H

#include "cfg.h"

/* Runs until SIGTERM or SIGINT. Returns the process exit status (0 after a clean stop,
 * 1 if start-up failed; the reason is logged). */
int srv_run(const struct cfg *cfg);

#endif
