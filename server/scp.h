/* scp: the DICOM listener (C-ECHO and C-STORE SCP), the only C++ (DCMTK) file of the server,
 * behind this C header. One acceptor thread receives association requests, applies the
 * allow-list and the association limit (A-ASSOCIATE-RJ), and starts one thread per accepted
 * association; each association runs DCMTK's blocking DIMSE loop and hands every instance to
 * ingest (validation, durable store, index) before answering. */
#ifndef SCP_H
#define SCP_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#include "cfg.h"
#include "ingest.h"

struct scp;

/* Loads the DICOM dictionary check, opens the listening socket on cfg->dicom_bind:dicom_port and
 * starts the acceptor thread. cfg and g are borrowed and must outlive the scp. */
int scp_start(const struct cfg *cfg, struct ingest *g, struct scp **out, char *err, size_t errlen);
/* Stops accepting, waits up to grace_s for associations in flight to end, aborts the rest,
 * and frees the scp. Returns 0, or the number of association threads that did not end even
 * after their sockets were shut down (then the scp is left allocated for them and the caller
 * must not free what they use: the ingest and the index). NULL is a no-op returning 0. */
int scp_stop(struct scp *s, int grace_s);
/* Associations currently running. */
int scp_active(struct scp *s);

#ifdef __cplusplus
}
#endif

#endif
