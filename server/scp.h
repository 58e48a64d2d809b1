/* scp: the DICOM listener (C-ECHO and C-STORE SCP), the only C++ (DCMTK) file of the server,
 * behind this C header. One acceptor thread accepts TCP connections on dicom_bind (IPv4, IPv6,
 * or both with "::"), on dicom_port and, when set, dicom_tls_port (DICOM over TLS), counts each
 * against max_associations and max_associations_per_peer at once, and gives it a thread: that
 * thread reads the A-ASSOCIATE-RQ within association_request_timeout_s, applies the called AE
 * title, the allow-list and the limits (A-ASSOCIATE-RJ), and runs DCMTK's blocking DIMSE loop,
 * handing every instance to ingest (validation, durable store, index) before answering. */
#ifndef SCP_H
#define SCP_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#include "cfg.h"
#include "ingest.h"

struct scp;

/* Checks the DICOM dictionary, sets up TLS (dicom_tls_*: certificate, key, CA), opens the
 * listening sockets on cfg->dicom_bind (dicom_port, dicom_tls_port) and starts the acceptor
 * thread; logs the allow-list's host names with the addresses they resolved to. cfg and g are
 * borrowed and must outlive the scp. TP_ECONFIG (a TLS file that cannot be loaded, a key that is
 * not the certificate's), TP_EIO (cannot listen), with detail in err. */
int scp_start(const struct cfg *cfg, struct ingest *g, struct scp **out, char *err, size_t errlen);
/* Stops accepting, waits up to grace_s for associations in flight to end, aborts the rest,
 * and frees the scp. Returns 0, or the number of association threads that did not end even
 * after their sockets were shut down (then the scp is left allocated for them and the caller
 * must not free what they use: the ingest and the index). NULL is a no-op returning 0. */
int scp_stop(struct scp *s, int grace_s);
/* Association slots in use (of max_associations): connections reading their request, and
 * associations running. */
int scp_active(struct scp *s);

#ifdef __cplusplus
}
#endif

#endif
