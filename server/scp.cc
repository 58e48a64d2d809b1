/* scp: DCMTK adapter for the DICOM listener (see scp.h). All DCMTK use of the server is in
 * this file; the policy it applies lives in ingest.c, in plain C.
 *
 * DESIGN.
 * - Threads and slots: one acceptor thread polls the listening sockets (plain DICOM and DICOM
 *   over TLS) and only accepts: it never reads from a peer. Each accepted connection takes a slot
 *   at once, counted against max_associations and, by peer address, max_associations_per_peer,
 *   and gets a thread of its own, which reads the A-ASSOCIATE-RQ within
 *   association_request_timeout_s (else the connection is closed and the slot freed) and then
 *   runs the association. A connection beyond either limit takes one of SCP_REJECTORS rejector
 *   slots instead: its thread reads the request with the same timer and answers A-ASSOCIATE-RJ
 *   (transient, service provider, local limit exceeded); with every rejector busy too, the
 *   connection is closed at once. So silent connections hold a slot for seconds, never the
 *   acceptor, and one host cannot take every slot. DCMTK's association calls are blocking;
 *   nothing here runs on the libuv loop.
 * - Handing a socket to DCMTK: dcmnet only takes a connection by accept(2) on its own listening
 *   socket or from the process-wide dcmExternalSocketHandle (inetd mode), and it reads the
 *   A-ASSOCIATE-RQ inside ASC_receiveAssociation. So each connection thread first reads the whole
 *   RQ PDU itself (after the TLS handshake on the TLS port) with the short timer, and then, under
 *   one mutex, sets dcmExternalSocketHandle and calls ASC_receiveAssociation, whose transport
 *   layer (handoff_layer) hands DCMTK that connection with the RQ's bytes in front of it
 *   (readahead_conn). Under the mutex DCMTK only parses bytes already in memory; no peer can
 *   hold it. The network is created without a listening socket of DCMTK's (see scp_start).
 * - Addresses: the listening sockets are ours, IPv4 or IPv6 ("::" takes both families; an
 *   IPv4 caller then appears as ::ffff:a.b.c.d and is recorded as a.b.c.d). The peer address is
 *   taken from accept(2), not from DCMTK, which formats only IPv4 (it would print an IPv6
 *   caller as 0.0.0.0).
 * - TLS (dicom_tls_port): DCMTK's dcmtls (OpenSSL), the non-downgrading BCP 195 profile (TLS 1.2
 *   and 1.3 only, as the HTTPS side), the certificate and key from the config; a client
 *   certificate is required and verified against dicom_tls_ca when it is set. The same AE checks,
 *   limits and storage as the plain port.
 * - TCP_NODELAY: DCMTK 3.6.7 sets it on each accepted socket when the environment variable
 *   TCP_NODELAY is non-zero (dul.cc, "DUL: disabling Nagle algorithm as requested at runtime");
 *   scp_start sets it before the network is created. Without it, Nagle's algorithm and the
 *   peer's delayed ACK stall every C-STORE response by ~40 ms.
 * - Reverse DNS is disabled (dcmDisableGethostbyaddr): the allow-list matches numeric addresses
 *   (its host names are resolved once, at start-up: cfg.c), and a slow resolver must not stall
 *   an association.
 * - Durability, config `sync`: "file" (the default): store_writer_seal only closes the file (no
 *   fsync); ingest_commit_sealed then names it and, for a new instance, fsyncs the file and its
 *   directory while the row commits and its WAL is flushed (ingest.c DESIGN, idx_sqlite.c DESIGN);
 *   "filesystem" does not fsync the file on its own: once it is renamed into place, one syncfs of
 *   the data file system (through a descriptor opened before the file was written, so that any
 *   write-back error since is reported to this instance) makes its data, inode and name durable,
 *   then the row commits and its WAL is flushed (ingest_commit_unsynced; see store.c for why this
 *   is one device flush instead of two, and what the index adds). syncfs also writes back
 *   everything else dirty on that file system (the worker's results, other programs), so it is
 *   only the faster choice when DATA has a file system of its own; hence not the default.
 * - Bit-preserving receive (handle_store): a fresh meta header, then the dataset's bytes exactly
 *   as they arrive in the PDVs (DIMSE_receiveDataSetInFile into a stream over a store_writer,
 *   which hashes them as they are written), go to a file under DATA/tmp; nothing is parsed or
 *   re-encoded on the way in. Then only the header is parsed: from the file's first 64 KiB, kept
 *   in memory as they were written (parse_head: enough when the parse reaches the top-level Pixel
 *   Data element, or the whole file fits), else read back from the file (loadFile with a 4 KiB read
 *   limit: the pixel data and other large values stay on disk); checked by ingest and committed;
 *   the C-STORE response is sent after the commit. Parsing from memory saves the stdio reads and
 *   seeks of loadFile (about a sixth of the parse's CPU, 14 system calls per instance). Compared
 *   with receiving into a DcmDataset and writing it out again, this saves the parse of every
 *   element into memory, a copy of the pixel data and the re-serialisation, and keeps the
 *   sender's exact encoding. A refusal before the dataset (free space, no tmp file) drains it with
 *   DIMSE_ignoreDataSet; a broken association ends its file at once (unnamed while written, it
 *   disappears with its descriptor; named, it is removed; a crash leaves at most a named one in
 *   DATA/tmp, emptied at the next start).
 * - Stop: the acceptor polls a flag every 200 ms; associations in flight may finish within
 *   the grace period, then their sockets are shut down, which makes their blocking reads fail. */
#include "scp.h"

extern "C" {
#include "log.h"
#include "ingest.h"
#include "metrics.h"
#include "store.h"
#include "tp_err.h"
}

#include "dcmtk/config/osconfig.h"
#include "dcmtk/dcmdata/dcdeftag.h"
#include "dcmtk/dcmdata/dcdict.h"
#include "dcmtk/dcmdata/dcfilefo.h"
#include "dcmtk/dcmdata/dcistrmb.h"
#include "dcmtk/dcmdata/dcmetinf.h"
#include "dcmtk/dcmdata/dcuid.h"
#include "dcmtk/dcmdata/dcostrma.h"
#include "dcmtk/dcmdata/dcwcache.h"
#include "dcmtk/dcmdata/dcxfer.h"
#include "dcmtk/dcmnet/assoc.h"
#include "dcmtk/dcmnet/dcmtrans.h"
#include "dcmtk/dcmnet/dimse.h"
#include "dcmtk/dcmnet/diutil.h"
#include "dcmtk/dcmnet/dul.h"
#include "dcmtk/dcmtls/tlslayer.h"
#include "dcmtk/oflog/oflog.h"

#include <openssl/bio.h>
#include <openssl/x509.h>

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <atomic>

#define SCP_REJECTORS 32         /* connections beyond the limits being answered A-ASSOCIATE-RJ at once */
#define SCP_RQ_MAX (1024 * 1024) /* the largest A-ASSOCIATE-RQ read (dcmAssociatePDUSizeLimit's default) */
#define SCP_LISTENERS 2          /* listening sockets: plain DICOM, DICOM over TLS */

namespace {

struct slot {
  int used;            /* a thread owns this slot */
  int fd;              /* its socket (for shutdown at stop), -1 when closing */
  char peer[64];       /* the peer's numeric address (per-peer limit) */
};

/* DCMTK's transport layer for the one network: ASC_receiveAssociation's createConnection takes
 * the connection prepared by the thread that holds scp.hand_mu (see DESIGN). */
class handoff_layer : public DcmTransportLayer {
 public:
  handoff_layer() : next(NULL) {}
  DcmTransportConnection *createConnection(DcmNativeSocketType, OFBool)
  {
    DcmTransportConnection *c = next;
    next = NULL;
    return c;
  }
  DcmTransportConnection *next;  /* owned until taken; guarded by scp.hand_mu */
};

}  // namespace

struct scp {
  const struct cfg *cfg;
  struct ingest *g;
  T_ASC_Network *net;
  long max_pdu;
  pthread_t acceptor;
  int have_acceptor;
  int lfd[SCP_LISTENERS];        /* listening sockets, -1 when absent */
  int n_lfd;
  DcmTLSTransportLayer *tls;     /* the TLS port's context, or NULL */
  handoff_layer *layer;
  pthread_mutex_t hand_mu;       /* one ASC_receiveAssociation at a time (dcmExternalSocketHandle) */
  std::atomic<int> stop;
  pthread_mutex_t mu;
  pthread_cond_t cv;   /* signalled when a connection thread ends */
  int n_active;        /* connection threads alive (slots and rejectors) */
  int n_assoc;         /* slots used of max_associations */
  int n_slots;         /* max_associations + SCP_REJECTORS; [0, max_associations) are associations */
  struct slot *slots;
  std::atomic<unsigned long> seq;  /* association numbers for the log */
};

namespace {

struct conn {
  struct scp *s;
  T_ASC_Association *assoc;
  int fd;              /* the association's socket (TCP_QUICKACK) */
  int slot;
  int tls;             /* accepted on the TLS port */
  int rejector;        /* beyond a limit: read the request, answer A-ASSOCIATE-RJ */
  char limit[160];     /* which limit, for the log */
  double t_accept;     /* now_ms() at accept(2): the request timer runs from here */
  unsigned long id;
  char calling[17];
  char peer[64];
  long stored, refused, echoed;
  double t_last_rsp;   /* when the last C-STORE response had been sent (debug timings) */
  double t_cmd;        /* when the current command arrived */
};

const char *cond_text(const OFCondition &c) { return c.text() ? c.text() : "?"; }

int is_storage(const char *uid)
{
  for (int i = 0; i < numberOfDcmAllStorageSOPClassUIDs; i++)
    if (strcmp(uid, dcmAllStorageSOPClassUIDs[i]) == 0) return 1;
  return 0;
}

/* Accept each proposed context of Verification or a known storage class with the first of the
 * proposed transfer syntaxes that DCMTK knows (the sender's preference order). */
void negotiate(T_ASC_Association *assoc, int *n_accepted)
{
  T_ASC_Parameters *p = assoc->params;
  int n = ASC_countPresentationContexts(p);
  *n_accepted = 0;
  for (int i = 0; i < n; i++) {
    T_ASC_PresentationContext pc;
    if (ASC_getPresentationContext(p, i, &pc).bad()) continue;
    int verification = strcmp(pc.abstractSyntax, UID_VerificationSOPClass) == 0;
    if (!verification && !is_storage(pc.abstractSyntax)) {
      ASC_refusePresentationContext(p, pc.presentationContextID, ASC_P_ABSTRACTSYNTAXNOTSUPPORTED);
      continue;
    }
    const char *chosen = NULL;
    for (int t = 0; t < pc.transferSyntaxCount && !chosen; t++) {
      DcmXfer x(pc.proposedTransferSyntaxes[t]);
      if (x.getXfer() != EXS_Unknown) chosen = pc.proposedTransferSyntaxes[t];
    }
    if (!chosen) {
      ASC_refusePresentationContext(p, pc.presentationContextID, ASC_P_TRANSFERSYNTAXESNOTSUPPORTED);
      continue;
    }
    if (ASC_acceptPresentationContext(p, pc.presentationContextID, chosen).good()) (*n_accepted)++;
  }
}

/* A DCMTK consumer writing into a store_writer (hashed as written). A write error is kept
 * (error()) but the bytes are still accepted, so that the rest of the dataset is drained from
 * the association and the instance gets its refusal while the association goes on. */
/* The first HEAD_MAX bytes of the file are also kept in memory, so that the header can be parsed
 * from there instead of being read back from the file (parse_head). */
#define HEAD_MAX (64 * 1024)

class WriterConsumer : public DcmConsumer {
 public:
  explicit WriterConsumer(struct store_writer *w) : w_(w), err_(0), head_n_(0) {}
  OFBool good() const { return OFTrue; }
  OFCondition status() const { return EC_Normal; }
  OFBool isFlushed() const { return OFTrue; }
  offile_off_t avail() const { return OFstatic_cast(offile_off_t, 1) << 30; }
  offile_off_t write(const void *buf, offile_off_t len)
  {
    if (len <= 0) return 0;
    if (!err_) err_ = store_writer_write(w_, buf, (size_t)len);
    if (head_n_ < HEAD_MAX) {
      size_t k = (size_t)len < HEAD_MAX - head_n_ ? (size_t)len : HEAD_MAX - head_n_;
      memcpy(head_ + head_n_, buf, k);
      head_n_ += k;
    }
    return len;
  }
  void flush() {}
  int error() const { return err_; }
  const unsigned char *head() const { return head_; }
  size_t head_len() const { return head_n_; }

 private:
  struct store_writer *w_;
  int err_;
  size_t head_n_;
  unsigned char head_[HEAD_MAX];
};

/* Parses the meta header and the dataset's attributes from the file's first bytes (kept in
 * memory as they were written) rather than reading the file back. Returns 1 when the parse is
 * complete for extract(): the whole file was in the buffer and parsed, or the parse reached the
 * top-level Pixel Data element (every attribute before it was read; of Pixel Data only its
 * length and encoding are used). 0: the header is longer than the buffer or did not parse here;
 * the caller reads the file (loadFile), which gives the error's text too. */
int parse_head(DcmFileFormat &ff, const unsigned char *buf, size_t n, int64_t file_size)
{
  DcmInputBufferStream in;
  in.setBuffer(buf, (offile_off_t)n);
  in.setEos();
  ff.transferInit();
  OFCondition c = ff.read(in, EXS_Unknown, EGL_noChange, 4096);
  ff.transferEnd();
  in.releaseBuffer();
  if (c.good() && (int64_t)n == file_size) return 1;
  DcmElement *px = NULL;
  return ff.getMetaInfo() && ff.getMetaInfo()->tagExists(DCM_TransferSyntaxUID) &&
         ff.getDataset()->findAndGetElement(DCM_PixelData, px).good() && px;
}

class WriterStream : public DcmOutputStream {
 public:
  explicit WriterStream(DcmConsumer *c) : DcmOutputStream(c) {}
};

OFString get_str(DcmDataset *ds, const DcmTagKey &tag)
{
  OFString v;
  if (ds->findAndGetOFStringArray(tag, v).bad()) v.clear();
  return v;
}

/* get_str, searched into the sequences too (the first occurrence). */
OFString get_deep(DcmDataset *ds, const DcmTagKey &tag)
{
  OFString v;
  if (ds->findAndGetOFStringArray(tag, v, OFTrue).bad()) v.clear();
  return v;
}

long get_us(DcmDataset *ds, const DcmTagKey &tag)
{
  Uint16 v = 0;
  return ds->findAndGetUint16(tag, v).good() ? (long)v : 0;
}

int get_is(DcmDataset *ds, const DcmTagKey &tag, long *out)
{
  Sint32 v = 0;
  if (ds->findAndGetSint32(tag, v).good()) { *out = v; return 1; }
  return 0;
}

/* Delayed ACKs off for a while. A sender with Nagle's algorithm on (storescu's default) holds
 * the last partial segment of each PDU until everything before it is acknowledged; with the
 * receiver's delayed ACK that is a ~40 ms stall per instance. Linux leaves quick-ACK mode on
 * its own, so it is re-armed on every progress callback (each received PDV) and before each
 * command. */
void quickack(int fd)
{
  if (fd < 0) return;
  int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_QUICKACK, &one, sizeof one);
}

double now_ms()
{
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}

void progress_cb(void *arg, unsigned long) { quickack(static_cast<struct conn *>(arg)->fd); }

/* The attributes of a parsed dataset, as strings owned here (ingest_attrs borrows them). */
struct attrs {
  OFString sop_class, sop_uid, study, series, pid, pname, sdate, sdesc, acc, mod, serdesc, ipp, ps, iop;
  OFString prio, wdate, wtime, tzo;   /* the scheduler's tags (ingest.h) */
  struct ingest_attrs a;
};

void extract(DcmDataset *ds, const T_DIMSE_C_StoreRQ *req, const char *ts_uid, struct attrs *x)
{
  x->sop_class = get_str(ds, DCM_SOPClassUID);
  x->sop_uid = get_str(ds, DCM_SOPInstanceUID);
  x->study = get_str(ds, DCM_StudyInstanceUID);
  x->series = get_str(ds, DCM_SeriesInstanceUID);
  x->pid = get_str(ds, DCM_PatientID);
  x->pname = get_str(ds, DCM_PatientName);
  x->sdate = get_str(ds, DCM_StudyDate);
  x->sdesc = get_str(ds, DCM_StudyDescription);
  x->acc = get_str(ds, DCM_AccessionNumber);
  x->mod = get_str(ds, DCM_Modality);
  x->serdesc = get_str(ds, DCM_SeriesDescription);
  x->ipp = get_str(ds, DCM_ImagePositionPatient);
  x->ps = get_str(ds, DCM_PixelSpacing);
  x->iop = get_str(ds, DCM_ImageOrientationPatient);
  /* urgency and requested time: in the Request Attributes Sequence (0040,0275) of an image, or at
   * the top level; searched into the sequences (the first found) */
  x->prio = get_deep(ds, DCM_RequestedProcedurePriority);
  x->wdate = get_deep(ds, DCM_ScheduledProcedureStepStartDate);
  x->wtime = get_deep(ds, DCM_ScheduledProcedureStepStartTime);
  x->tzo = get_str(ds, DCM_TimezoneOffsetFromUTC);
  struct ingest_attrs *a = &x->a;
  memset(a, 0, sizeof *a);
  a->cmd_sop_class = req->AffectedSOPClassUID;
  a->cmd_sop_uid = req->AffectedSOPInstanceUID;
  a->sop_class = x->sop_class.c_str();
  a->sop_uid = x->sop_uid.c_str();
  a->study_uid = x->study.c_str();
  a->series_uid = x->series.c_str();
  a->transfer_syntax_uid = ts_uid;
  a->patient_id = x->pid.c_str();
  a->patient_name = x->pname.c_str();
  a->study_date = x->sdate.c_str();
  a->study_description = x->sdesc.c_str();
  a->accession_number = x->acc.c_str();
  a->modality = x->mod.c_str();
  a->series_description = x->serdesc.c_str();
  a->image_position = x->ipp.empty() ? NULL : x->ipp.c_str();
  a->pixel_spacing = x->ps.empty() ? NULL : x->ps.c_str();
  a->priority = x->prio.c_str();
  a->want_date = x->wdate.c_str();
  a->want_time = x->wtime.c_str();
  a->tz_offset = x->tzo.c_str();
  a->dimse_high = req->Priority == DIMSE_PRIORITY_HIGH;
  a->image_orientation = x->iop.empty() ? NULL : x->iop.c_str();
  a->has_series_number = get_is(ds, DCM_SeriesNumber, &a->series_number);
  a->has_instance_number = get_is(ds, DCM_InstanceNumber, &a->instance_number);
  a->rows = get_us(ds, DCM_Rows);
  a->columns = get_us(ds, DCM_Columns);
  a->samples_per_pixel = get_us(ds, DCM_SamplesPerPixel);
  a->bits_allocated = get_us(ds, DCM_BitsAllocated);
  long frames = 0;
  if (get_is(ds, DCM_NumberOfFrames, &frames) && frames > 0) a->frames = frames;
  DcmXfer xfer(ts_uid);
  DcmElement *px = NULL;
  if (ds->findAndGetElement(DCM_PixelData, px).good() && px) {
    a->has_pixel_data = 1;
    a->pixel_encapsulated = xfer.isEncapsulated() || px->getLengthField() == DCM_UndefinedLength;
    a->pixel_length = a->pixel_encapsulated ? 0 : (uint64_t)px->getLengthField();
  }
  /* the file is already written: the free-space rule looks at what is left */
  a->dataset_bytes = 0;
}

/* The file meta information of a received instance (PS3.10 7.1), from the C-STORE command
 * and the presentation context, written in front of the dataset's bytes. */
OFCondition write_meta(DcmOutputStream &out, const T_DIMSE_C_StoreRQ *req, const char *ts_uid, const char *calling)
{
  DcmMetaInfo mi;
  Uint8 version[2] = {0, 1};
  OFCondition c = mi.putAndInsertUint8Array(DCM_FileMetaInformationVersion, version, 2);
  if (c.good()) c = mi.putAndInsertString(DCM_MediaStorageSOPClassUID, req->AffectedSOPClassUID);
  if (c.good()) c = mi.putAndInsertString(DCM_MediaStorageSOPInstanceUID, req->AffectedSOPInstanceUID);
  if (c.good()) c = mi.putAndInsertString(DCM_TransferSyntaxUID, ts_uid);
  if (c.good()) c = mi.putAndInsertString(DCM_ImplementationClassUID, OFFIS_IMPLEMENTATION_CLASS_UID);
  if (c.good()) c = mi.putAndInsertString(DCM_ImplementationVersionName, OFFIS_DTK_IMPLEMENTATION_VERSION_NAME);
  if (c.good() && *calling) c = mi.putAndInsertString(DCM_SourceApplicationEntityTitle, calling);
  if (c.good())
    c = mi.computeGroupLengthAndPadding(EGL_withGL, EPD_noChange, EXS_LittleEndianExplicit, EET_ExplicitLength);
  if (c.good()) {
    mi.transferInit();
    c = mi.write(out, EXS_LittleEndianExplicit, EET_ExplicitLength, NULL);
    mi.transferEnd();
  }
  return c;
}

/* One C-STORE, bit-preserving: the dataset's bytes go from the PDVs straight into a file under
 * DATA/tmp behind a fresh meta header (hashed as written, no dataset parse on the way in);
 * then only the header is parsed (from the in-memory copy of the file's start, or back from the
 * file: values above 4 KiB, such as the pixel data, are not read), checked, and the instance
 * committed by ingest; the response is sent
 * after the commit. Returns a bad condition only when the association itself failed. */
OFCondition handle_store(struct conn *c, T_ASC_PresentationContextID pres, T_DIMSE_C_StoreRQ *req)
{
  struct ingest *g = c->s->g;
  int timeout = c->s->cfg->association_timeout_s;
  T_DIMSE_C_StoreRSP rsp;
  memset(&rsp, 0, sizeof rsp);
  rsp.DimseStatus = STATUS_Success;
  rsp.MessageIDBeingRespondedTo = req->MessageID;
  rsp.DataSetType = DIMSE_DATASET_NULL;
  OFStandard::strlcpy(rsp.AffectedSOPClassUID, req->AffectedSOPClassUID, sizeof rsp.AffectedSOPClassUID);
  OFStandard::strlcpy(rsp.AffectedSOPInstanceUID, req->AffectedSOPInstanceUID, sizeof rsp.AffectedSOPInstanceUID);
  rsp.opts = O_STORE_AFFECTEDSOPCLASSUID | O_STORE_AFFECTEDSOPINSTANCEUID;
  if (req->opts & O_STORE_RQ_BLANK_PADDING) rsp.opts |= O_STORE_RSP_BLANK_PADDING;

  struct ingest_result res;
  memset(&res, 0, sizeof res);
  unsigned status = INGEST_SUCCESS;
  char comment[96] = "";
  const char *sop = req->AffectedSOPInstanceUID;
  double t0 = now_ms(), t1 = t0, t2 = t0;
  OFCondition cond = EC_Normal;
  T_ASC_PresentationContext pc;
  char ts_uid[65] = "";
  char tmp[STORE_PATH_MAX] = "";
  struct store_writer *wr = NULL;
  int rc = 0, sealed = 0, sync_fd = -1;

  if (ASC_findAcceptedPresentationContext(c->assoc->params, pres, &pc).good())
    snprintf(ts_uid, sizeof ts_uid, "%s", pc.acceptedTransferSyntax);
  if (!*ts_uid) {
    status = INGEST_CANNOT_PROCESS;
    snprintf(comment, sizeof comment, "no accepted presentation context %u", (unsigned)pres);
  } else if ((rc = ingest_check_space(g, 0, &res)) != 0) {
    status = res.status;
    snprintf(comment, sizeof comment, "%s", res.comment);
  } else if ((rc = ingest_open_writer(g, c->s->cfg->sync == CFG_SYNC_FS, &wr, tmp, sizeof tmp)) != 0) {
    log_error("scp", "cannot create a temporary file assoc=%lu error=%s", c->id, tp_strerror(rc));
    status = INGEST_OUT_OF_RES;
    snprintf(comment, sizeof comment, "%s", rc == TP_ENOSPC ? "disk full" : "cannot write the file");
  }
  if (!wr) {
    /* refused before anything is written: drain the dataset, answer */
    DIC_UL bytes = 0, pdvs = 0;
    cond = DIMSE_ignoreDataSet(c->assoc, DIMSE_NONBLOCKING, timeout, &bytes, &pdvs);
    if (cond.bad()) return cond;
  } else {
    WriterConsumer consumer(wr);
    WriterStream stream(&consumer);
    T_ASC_PresentationContextID data_pres = 0;
    OFCondition mc = write_meta(stream, req, ts_uid, c->calling);
    /* blocking reads: one poll per instance instead of one per PDU; a stalled peer is still cut
     * off after association_timeout_s by the socket's receive timeout (dcmSocketReceiveTimeout) */
    cond = DIMSE_receiveDataSetInFile(c->assoc, DIMSE_BLOCKING, timeout, &data_pres, &stream, progress_cb, c);
    if (cond.bad()) {
      /* the peer vanished, aborted or stalled mid-dataset: nothing is kept */
      store_writer_abort(wr);
      return cond;
    }
    t1 = now_ms();
    int64_t fsize = 0;
    char fhash[STORE_HASH_HEX];
    char werr[256] = "";
    rc = consumer.error();
    if (mc.bad() || rc) {
      store_writer_abort(wr);
      log_error("scp", "cannot write instance assoc=%lu sop=%s error=\"%s\"", c->id, sop,
                mc.bad() ? cond_text(mc) : tp_strerror(rc));
      status = INGEST_OUT_OF_RES;
      snprintf(comment, sizeof comment, "%s", rc == TP_ENOSPC ? "disk full" : "cannot write the file");
    } else if ((rc = c->s->cfg->sync == CFG_SYNC_FS ? store_writer_close(wr, &fsize, fhash, &sync_fd, werr, sizeof werr)
                                                     : store_writer_seal(wr, &fsize, fhash, werr, sizeof werr)) != 0) {
      log_error("scp", "cannot write instance assoc=%lu sop=%s error=\"%s\"", c->id, sop, werr);
      status = INGEST_OUT_OF_RES;
      snprintf(comment, sizeof comment, "%s", rc == TP_ENOSPC ? "disk full" : "cannot write the file");
    } else if (data_pres != pres) {
      store_discard(tmp);
      store_sync_drop(sync_fd);
      status = INGEST_CANNOT_PROCESS;
      snprintf(comment, sizeof comment, "dataset sent on another presentation context than its command");
    } else {
      sealed = 1;
      t2 = now_ms();
      DcmFileFormat head, whole, *ffp = &head;
      OFCondition lc = EC_Normal;
      if (!parse_head(head, consumer.head(), consumer.head_len(), fsize)) {
        log_debug("scp", "header parsed from the file assoc=%lu sop=%s size=%lld", c->id, sop, (long long)fsize);
        ffp = &whole;
        lc = whole.loadFile(tmp, EXS_Unknown, EGL_noChange, 4096, ERM_fileOnly);
      }
      DcmFileFormat &ff = *ffp;
      struct attrs x;
      if (lc.bad()) {
        store_discard(tmp);
        store_sync_drop(sync_fd);
        status = INGEST_CANNOT_PROCESS;
        snprintf(comment, sizeof comment, "dataset cannot be parsed: %s", cond_text(lc));
      } else {
        extract(ff.getDataset(), req, ts_uid, &x);
        if ((rc = ingest_check(g, &x.a, &res)) != 0) {
          store_discard(tmp);
          store_sync_drop(sync_fd);
        } else {
          rc = sync_fd >= 0 ? ingest_commit_unsynced(g, &x.a, tmp, fsize, fhash, sync_fd, &res)
                            : ingest_commit_sealed(g, &x.a, tmp, fsize, fhash, &res);
        }
        status = res.status;
        snprintf(comment, sizeof comment, "%s", res.comment);
      }
    }
  }
  if (status == INGEST_SUCCESS) {
    c->stored++;
    metrics_instance(res.outcome == INGEST_STORED || res.outcome == INGEST_REPLACED ? "stored" : "duplicate");
    log_debug("scp", "stored assoc=%lu sop=%s gap_ms=%.2f receive_ms=%.2f write_ms=%.2f commit_ms=%.2f", c->id, sop,
              c->t_last_rsp > 0 ? c->t_cmd - c->t_last_rsp : 0.0, t1 - c->t_cmd, t2 - t1, now_ms() - t2);
  } else {
    c->refused++;
    metrics_instance("refused");
    log_warn("scp", "instance refused assoc=%lu sop=%s status=0x%04X reason=\"%s\"%s", c->id, sop, status, comment,
             sealed ? "" : " (before indexing)");
  }
  rsp.DimseStatus = (DIC_US)status;
  DcmDataset *detail = NULL;
  if (status != INGEST_SUCCESS && *comment) {
    /* ErrorComment is LO: at most 64 characters */
    comment[64] = 0;
    detail = new DcmDataset;
    detail->putAndInsertString(DCM_ErrorComment, comment);
  }
  cond = DIMSE_sendStoreResponse(c->assoc, pres, req, &rsp, detail);
  delete detail;
  c->t_last_rsp = now_ms();
  return cond;
}

void release_slot(struct conn *c)
{
  struct scp *s = c->s;
  pthread_mutex_lock(&s->mu);
  s->slots[c->slot].fd = -1;
  pthread_mutex_unlock(&s->mu);
}

void end_slot(struct conn *c)
{
  struct scp *s = c->s;
  pthread_mutex_lock(&s->mu);
  s->slots[c->slot].used = 0;
  s->slots[c->slot].peer[0] = 0;
  if (c->slot < s->cfg->max_associations) s->n_assoc--;
  s->n_active--;
  pthread_cond_broadcast(&s->cv);
  pthread_mutex_unlock(&s->mu);
}

/* The subject of a TLS peer's certificate (RFC 2253, e.g. "CN=ct01,O=Hospital"), for the log;
 * "" without one. */
void peer_subject(T_ASC_Association *assoc, char *out, size_t n)
{
  *out = 0;
  unsigned long len = DUL_getPeerCertificateLength(assoc->DULassociation);
  if (len == 0 || len > 65536) return;
  unsigned char *der = static_cast<unsigned char *>(malloc(len));
  if (!der) return;
  const unsigned char *p = der;
  X509 *x = NULL;
  BIO *b = NULL;
  if (DUL_getPeerCertificate(assoc->DULassociation, der, len) == len && (x = d2i_X509(NULL, &p, (long)len)) &&
      (b = BIO_new(BIO_s_mem()))) {
    X509_NAME_print_ex(b, X509_get_subject_name(x), 0, XN_FLAG_RFC2253);
    int k = BIO_read(b, out, (int)n - 1);
    out[k > 0 ? k : 0] = 0;
    for (char *q = out; *q; q++)
      if (*q == '"' || (unsigned char)*q < 0x20) *q = '?';  /* the log's quoting */
  }
  BIO_free(b);
  X509_free(x);
  free(der);
}

/* Runs an accepted association to its end (released, aborted, timed out, broken); the caller
 * frees its slot. */
void assoc_main(struct conn *c)
{
  struct scp *s = c->s;
  T_ASC_Association *assoc = c->assoc;
  int n_acc = 0;
  const char *end = "released";
  int aborted = 0;
  negotiate(assoc, &n_acc);
  ASC_setAPTitles(assoc->params, NULL, NULL, s->cfg->aet);
  OFCondition cond = ASC_acknowledgeAssociation(assoc);
  if (cond.bad()) {
    log_warn("scp", "cannot acknowledge association assoc=%lu error=\"%s\"", c->id, cond_text(cond));
    end = "failed";
    goto done;
  }
  {
    char cert[300] = "";
    if (c->tls) peer_subject(assoc, cert, sizeof cert);
    log_info("scp", "association accepted assoc=%lu calling=%s peer=%s%s%s%s%s contexts=%d", c->id, c->calling, c->peer,
             c->tls ? " tls=1" : "", *cert ? " cert=\"" : "", cert, *cert ? "\"" : "", n_acc);
  }
  for (;;) {
    T_ASC_PresentationContextID pres = 0;
    T_DIMSE_Message msg;
    quickack(c->fd);
    cond = DIMSE_receiveCommand(assoc, DIMSE_NONBLOCKING, s->cfg->association_timeout_s, &pres, &msg, NULL);
    c->t_cmd = now_ms();
    if (cond == DUL_PEERREQUESTEDRELEASE) {
      ASC_acknowledgeRelease(assoc);
      break;
    }
    if (cond == DUL_PEERABORTEDASSOCIATION) { end = "aborted by peer"; break; }
    if (cond == DIMSE_NODATAAVAILABLE) {
      end = "idle timeout, aborted";
      ASC_abortAssociation(assoc);
      aborted = 1;
      break;
    }
    if (cond.bad()) {
      end = "broken";
      log_warn("scp", "association error assoc=%lu error=\"%s\"", c->id, cond_text(cond));
      ASC_abortAssociation(assoc);
      aborted = 1;
      break;
    }
    if (msg.CommandField == DIMSE_C_ECHO_RQ) {
      cond = DIMSE_sendEchoResponse(assoc, pres, &msg.msg.CEchoRQ, STATUS_Success, NULL);
      c->echoed++;
    } else if (msg.CommandField == DIMSE_C_STORE_RQ) {
      cond = handle_store(c, pres, &msg.msg.CStoreRQ);
    } else {
      log_warn("scp", "unsupported command assoc=%lu command=0x%04X", c->id, (unsigned)msg.CommandField);
      cond = DIMSE_BADCOMMANDTYPE;
    }
    if (cond == DIMSE_NODATAAVAILABLE) {
      end = "idle timeout, aborted";
      ASC_abortAssociation(assoc);
      aborted = 1;
      break;
    }
    if (cond.bad()) {
      end = "broken";
      log_warn("scp", "association error assoc=%lu error=\"%s\"", c->id, cond_text(cond));
      ASC_abortAssociation(assoc);
      aborted = 1;
      break;
    }
  }
done:
  release_slot(c);
  /* after an abort there is nothing to wait for: close at once (ASC_dropSCPAssociation would
   * wait for the peer to close first) */
  if (aborted) ASC_dropAssociation(assoc);
  else ASC_dropSCPAssociation(assoc);
  ASC_destroyAssociation(&assoc);
  log_info("scp", "association ended assoc=%lu how=\"%s\" stored=%ld refused=%ld echoes=%ld", c->id, end,
           c->stored, c->refused, c->echoed);
}

/* AE titles compare without their leading and trailing spaces (PS3.5 6.2: not significant). */
static bool aet_equal(const char *a, const char *b)
{
  while (*a == ' ') a++;
  while (*b == ' ') b++;
  size_t na = strlen(a), nb = strlen(b);
  while (na && a[na - 1] == ' ') na--;
  while (nb && b[nb - 1] == ' ') nb--;
  return na == nb && memcmp(a, b, na) == 0;
}

void reject(T_ASC_Association *assoc, T_ASC_RejectParametersResult result, T_ASC_RejectParametersSource source,
            T_ASC_RejectParametersReason reason)
{
  T_ASC_RejectParameters rej;
  rej.result = result;
  rej.source = source;
  rej.reason = reason;
  ASC_rejectAssociation(assoc, &rej);
}

/* The connection DCMTK gets (handoff_layer): the A-ASSOCIATE-RQ already read by the connection
 * thread is served first from memory, then everything goes to the real connection (TCP or TLS,
 * handshake done), which this owns. */
class readahead_conn : public DcmTransportConnection {
 public:
  readahead_conn(DcmTransportConnection *real, int fd, unsigned char *buf, size_t n)
      : DcmTransportConnection(fd), real_(real), buf_(buf), n_(n), pos_(0) {}
  ~readahead_conn() { delete real_; free(buf_); }
  OFCondition serverSideHandshake() { return EC_Normal; }  /* done before the handoff */
  OFCondition clientSideHandshake() { return real_->clientSideHandshake(); }
  OFCondition renegotiate(const char *suite) { return real_->renegotiate(suite); }
  ssize_t read(void *buf, size_t nbyte)
  {
    if (pos_ < n_) {
      size_t k = nbyte < n_ - pos_ ? nbyte : n_ - pos_;
      memcpy(buf, buf_ + pos_, k);
      pos_ += k;
      return (ssize_t)k;
    }
    return real_->read(buf, nbyte);
  }
  ssize_t write(void *buf, size_t nbyte) { return real_->write(buf, nbyte); }
  void close() { real_->close(); }
  void closeTransportConnection() { real_->closeTransportConnection(); }
  unsigned long getPeerCertificateLength() { return real_->getPeerCertificateLength(); }
  unsigned long getPeerCertificate(void *buf, unsigned long len) { return real_->getPeerCertificate(buf, len); }
  OFBool networkDataAvailable(int timeout) { return pos_ < n_ || real_->networkDataAvailable(timeout); }
  OFBool isTransparentConnection() { return real_->isTransparentConnection(); }
  using DcmTransportConnection::dumpConnectionParameters;
  OFString &dumpConnectionParameters(OFString &str) { return real_->dumpConnectionParameters(str); }

 private:
  DcmTransportConnection *real_;
  unsigned char *buf_;
  size_t n_, pos_;
};

void set_timeouts(int fd, int seconds)
{
  struct timeval tv;
  tv.tv_sec = seconds;
  tv.tv_usec = 0;
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
}

/* Reads exactly n bytes from tc (its socket fd) before deadline (now_ms() clock). 0, or -1 with
 * why set. Bytes TLS has already decrypted count as available (networkDataAvailable(0)); else
 * the socket is polled to the millisecond. */
int read_by(DcmTransportConnection *tc, int fd, unsigned char *p, size_t n, double deadline, char *why, size_t whylen)
{
  size_t got = 0;
  while (got < n) {
    double left = deadline - now_ms();
    struct pollfd pf = {fd, POLLIN, 0};
    if (left <= 0 || (!tc->networkDataAvailable(0) && poll(&pf, 1, (int)left + 1) <= 0)) {
      snprintf(why, whylen, got ? "the A-ASSOCIATE-RQ did not arrive in full in time" : "no A-ASSOCIATE-RQ in time");
      return -1;
    }
    ssize_t k = tc->read(p + got, n - got);
    if (k <= 0) {
      snprintf(why, whylen, "%s", k == 0 || got ? "closed by the peer" : "closed by the peer before its request");
      return -1;
    }
    got += (size_t)k;
  }
  return 0;
}

/* The connection thread's first part: the TLS handshake if any, the A-ASSOCIATE-RQ read within
 * association_request_timeout_s of the accept, and its handoff to DCMTK. 0 with *out set, or -1
 * with why set and the connection closed. */
int receive_rq(struct conn *c, T_ASC_Association **out, char *why, size_t whylen)
{
  struct scp *s = c->s;
  int tmo = s->cfg->association_request_timeout_s;
  double deadline = c->t_accept + tmo * 1000.0;
  unsigned char head[6], *buf = NULL;
  *out = NULL;
  /* the handshake's and the request's reads are cut off by the same short timer */
  set_timeouts(c->fd, tmo);
  DcmTransportConnection *real = NULL;
  if (c->tls) {
    real = s->tls->createConnection(c->fd, OFTrue);
    if (!real) {
      snprintf(why, whylen, "cannot start TLS on the connection");
      goto fail;
    }
    struct pollfd pf = {c->fd, POLLIN, 0};
    double left = deadline - now_ms();
    if (left <= 0 || poll(&pf, 1, (int)left) <= 0) {
      snprintf(why, whylen, "no TLS handshake in time");
      goto fail;
    }
    /* each read of the handshake may wait only what is left of the timer */
    int rest_s = (int)((deadline - now_ms() + 999) / 1000);
    set_timeouts(c->fd, rest_s > 0 ? rest_s : 1);
    OFCondition hc = real->serverSideHandshake();
    if (hc.bad()) {
      snprintf(why, whylen, "TLS handshake failed: %s", cond_text(hc));
      goto fail;
    }
  } else {
    real = new DcmTCPConnection(c->fd);
  }
  if (read_by(real, c->fd, head, sizeof head, deadline, why, whylen) != 0) goto fail;
  {
    uint32_t len = (uint32_t)head[2] << 24 | (uint32_t)head[3] << 16 | (uint32_t)head[4] << 8 | head[5];
    if (head[0] != 0x01) {
      snprintf(why, whylen, "not an A-ASSOCIATE-RQ (PDU type 0x%02X)", head[0]);
      goto fail;
    }
    if (len > SCP_RQ_MAX) {
      snprintf(why, whylen, "A-ASSOCIATE-RQ of %u bytes (at most %d)", len, SCP_RQ_MAX);
      goto fail;
    }
    buf = static_cast<unsigned char *>(malloc(sizeof head + len));
    if (!buf) {
      snprintf(why, whylen, "out of memory");
      goto fail;
    }
    memcpy(buf, head, sizeof head);
    if (read_by(real, c->fd, buf + sizeof head, len, deadline, why, whylen) != 0) goto fail;
    readahead_conn *ra = new readahead_conn(real, c->fd, buf, sizeof head + len);
    real = NULL;
    buf = NULL;
    T_ASC_Association *assoc = NULL;
    /* DCMTK now only parses bytes in memory: the mutex is held for microseconds */
    pthread_mutex_lock(&s->hand_mu);
    s->layer->next = ra;
    dcmExternalSocketHandle.set(c->fd);
    OFCondition cond = ASC_receiveAssociation(s->net, &assoc, s->max_pdu, NULL, NULL, c->tls ? OFTrue : OFFalse,
                                              DUL_NOBLOCK, tmo);
    dcmExternalSocketHandle.set(-1);
    DcmTransportConnection *untaken = s->layer->next;
    s->layer->next = NULL;
    pthread_mutex_unlock(&s->hand_mu);
    if (cond.bad()) {
      snprintf(why, whylen, "A-ASSOCIATE-RQ not accepted by DCMTK: %s", cond_text(cond));
      release_slot(c);
      delete untaken;  /* closes the socket if DCMTK never took it */
      if (assoc) {
        ASC_dropAssociation(assoc);
        ASC_destroyAssociation(&assoc);
      }
      return -1;
    }
    delete untaken;  /* NULL: DCMTK took the connection */
    /* from here DIMSE's own time-outs (association_timeout_s) apply */
    set_timeouts(c->fd, s->cfg->association_timeout_s);
    *out = assoc;
    return 0;
  }
fail:
  free(buf);
  /* the slot forgets the descriptor before it is closed (scp_stop shuts slots' sockets down) */
  release_slot(c);
  if (real) {
    real->close();  /* closes the socket too */
    delete real;
  } else {
    close(c->fd);
  }
  return -1;
}

void *conn_main(void *arg)
{
  struct conn *c = static_cast<struct conn *>(arg);
  struct scp *s = c->s;
  T_ASC_Association *assoc = NULL;
  char why[160] = "";
  if (receive_rq(c, &assoc, why, sizeof why) != 0) {
    log_warn("scp", "connection closed peer=%s%s reason=\"%s\" after_ms=%.0f", c->peer, c->tls ? " tls=1" : "", why,
             now_ms() - c->t_accept);
    release_slot(c);
    end_slot(c);
    delete c;
    return NULL;
  }
  c->id = s->seq.fetch_add(1) + 1;
  c->assoc = assoc;
  char called[17] = "";
  ASC_getAPTitles(assoc->params, c->calling, sizeof c->calling, called, sizeof called, NULL, 0);
  const char *reason = NULL, *metric = NULL;
  if (!aet_equal(called, s->cfg->aet)) {
    /* a PACS configured with another node's title is misrouted: say so at once (PS3.8 9.3.4:
     * called AE title not recognized) rather than store studies meant for someone else */
    log_warn("scp", "association rejected assoc=%lu calling=%s called=\"%s\" peer=%s reason=\"called AE title is not %s\"",
             c->id, c->calling, called, c->peer, s->cfg->aet);
    reject(assoc, ASC_RESULT_REJECTEDPERMANENT, ASC_SOURCE_SERVICEUSER, ASC_REASON_SU_CALLEDAETITLENOTRECOGNIZED);
    metric = "called_ae";
  } else if (!cfg_caller_allowed(s->cfg, c->calling, c->peer)) {
    log_warn("scp", "association rejected assoc=%lu calling=%s peer=%s reason=\"caller not in allowed_callers\"",
             c->id, c->calling, c->peer);
    reject(assoc, ASC_RESULT_REJECTEDPERMANENT, ASC_SOURCE_SERVICEUSER, ASC_REASON_SU_CALLINGAETITLENOTRECOGNIZED);
    metric = "caller";
  } else if (c->rejector) {
    reason = c->limit;
    log_warn("scp", "association rejected assoc=%lu calling=%s peer=%s reason=\"%s\"", c->id, c->calling, c->peer,
             reason);
    reject(assoc, ASC_RESULT_REJECTEDTRANSIENT, ASC_SOURCE_SERVICEPROVIDER_PRESENTATION_RELATED,
           ASC_REASON_SP_PRES_LOCALLIMITEXCEEDED);
    metric = "limit";
  }
  if (metric) {
    metrics_assoc_rejected(metric);
    release_slot(c);
    ASC_dropAssociation(assoc);
    ASC_destroyAssociation(&assoc);
  } else {
    metrics_assoc_opened();
    assoc_main(c);
    metrics_assoc_closed();
  }
  end_slot(c);
  delete c;
  return NULL;
}

/* The numeric address of a peer; an IPv4-mapped IPv6 address (a dual-stack listener's IPv4
 * caller) as the IPv4 address it is. */
void peer_name(const struct sockaddr_storage *ss, char *out, size_t n)
{
  snprintf(out, n, "?");
  if (ss->ss_family == AF_INET) {
    inet_ntop(AF_INET, &reinterpret_cast<const struct sockaddr_in *>(ss)->sin_addr, out, (socklen_t)n);
  } else if (ss->ss_family == AF_INET6) {
    const struct in6_addr *a = &reinterpret_cast<const struct sockaddr_in6 *>(ss)->sin6_addr;
    if (IN6_IS_ADDR_V4MAPPED(a)) inet_ntop(AF_INET, a->s6_addr + 12, out, (socklen_t)n);
    else inet_ntop(AF_INET6, a, out, (socklen_t)n);
  }
}

/* Takes a slot for a new connection: one of max_associations if both limits allow, else a
 * rejector slot (limit says which limit was reached); -1 when every rejector is busy too. */
int take_slot(struct scp *s, int fd, const char *peer, int *rejector, char *limit, size_t limitlen)
{
  int max = s->cfg->max_associations, per_peer = s->cfg->max_associations_per_peer, slot = -1, same = 0;
  pthread_mutex_lock(&s->mu);
  for (int i = 0; i < max; i++)
    if (s->slots[i].used && strcmp(s->slots[i].peer, peer) == 0) same++;
  *rejector = s->n_assoc >= max || same >= per_peer;
  if (s->n_assoc >= max) snprintf(limit, limitlen, "max_associations (%d) reached", max);
  else if (same >= per_peer) snprintf(limit, limitlen, "max_associations_per_peer (%d) reached for %s", per_peer, peer);
  for (int i = *rejector ? max : 0; i < (*rejector ? s->n_slots : max) && slot < 0; i++)
    if (!s->slots[i].used) slot = i;
  if (slot >= 0) {
    s->slots[slot].used = 1;
    s->slots[slot].fd = fd;
    snprintf(s->slots[slot].peer, sizeof s->slots[slot].peer, "%s", peer);
    s->n_active++;
    if (!*rejector) s->n_assoc++;
  }
  pthread_mutex_unlock(&s->mu);
  return slot;
}

void accept_one(struct scp *s, int lfd, int tls)
{
  struct sockaddr_storage ss;
  socklen_t len = sizeof ss;
  int fd = accept4(lfd, reinterpret_cast<struct sockaddr *>(&ss), &len, SOCK_CLOEXEC);
  if (fd < 0) {
    if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR && errno != ECONNABORTED)
      log_warn("scp", "accept failed error=\"%s\"", strerror(errno));
    return;
  }
  char peer[64];
  peer_name(&ss, peer, sizeof peer);
  int rejector = 0;
  char limit[160] = "";
  int slot = take_slot(s, fd, peer, &rejector, limit, sizeof limit);
  if (slot < 0) {
    /* beyond the limits and every rejector busy: closing now is still an answer at once */
    log_warn("scp", "connection closed peer=%s reason=\"%s; %d rejections already in progress\"", peer, limit,
             SCP_REJECTORS);
    metrics_assoc_rejected("limit");
    close(fd);
    return;
  }
  struct conn *c = new conn();
  c->s = s;
  c->slot = slot;
  c->fd = fd;
  c->tls = tls;
  c->rejector = rejector;
  snprintf(c->limit, sizeof c->limit, "%s", limit);
  snprintf(c->peer, sizeof c->peer, "%s", peer);
  c->t_accept = now_ms();
  pthread_t th;
  pthread_attr_t at;
  pthread_attr_init(&at);
  pthread_attr_setdetachstate(&at, PTHREAD_CREATE_DETACHED);
  if (pthread_create(&th, &at, conn_main, c) != 0) {
    log_error("scp", "cannot start a connection thread peer=%s", peer);
    metrics_assoc_rejected("thread");
    release_slot(c);
    close(fd);
    end_slot(c);
    delete c;
  }
  pthread_attr_destroy(&at);
}

void *acceptor_main(void *arg)
{
  struct scp *s = static_cast<struct scp *>(arg);
  struct pollfd pf[SCP_LISTENERS];
  while (!s->stop.load()) {
    for (int i = 0; i < s->n_lfd; i++) {
      pf[i].fd = s->lfd[i];
      pf[i].events = POLLIN;
      pf[i].revents = 0;
    }
    if (poll(pf, (nfds_t)s->n_lfd, 200) <= 0) continue;
    for (int i = 0; i < s->n_lfd && !s->stop.load(); i++)
      if (pf[i].revents & POLLIN) accept_one(s, s->lfd[i], s->tls && i == s->n_lfd - 1);
  }
  return NULL;
}

/* A non-blocking listening socket on addr:port. "::" takes IPv4 callers too (dual stack); another
 * IPv6 address only IPv6. 0, or TP_ECONFIG / TP_EIO with err set. */
int listen_on(const char *addr, int port, int *out, char *err, size_t errlen)
{
  struct sockaddr_storage ss;
  socklen_t len;
  memset(&ss, 0, sizeof ss);
  struct sockaddr_in *v4 = reinterpret_cast<struct sockaddr_in *>(&ss);
  struct sockaddr_in6 *v6 = reinterpret_cast<struct sockaddr_in6 *>(&ss);
  if (inet_pton(AF_INET, addr, &v4->sin_addr) == 1) {
    v4->sin_family = AF_INET;
    v4->sin_port = htons((uint16_t)port);
    len = sizeof *v4;
  } else if (inet_pton(AF_INET6, addr, &v6->sin6_addr) == 1) {
    v6->sin6_family = AF_INET6;
    v6->sin6_port = htons((uint16_t)port);
    len = sizeof *v6;
  } else {
    snprintf(err, errlen, "dicom_bind: bad address %s", addr);
    return TP_ECONFIG;
  }
  int fd = socket(ss.ss_family, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd < 0) {
    snprintf(err, errlen, "socket: %s", strerror(errno));
    return TP_EIO;
  }
  int one = 1, v6only = ss.ss_family == AF_INET6 && !IN6_IS_ADDR_UNSPECIFIED(&v6->sin6_addr);
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  if (ss.ss_family == AF_INET6) setsockopt(fd, IPPROTO_IPV6, IPV6_V6ONLY, &v6only, sizeof v6only);
  if (bind(fd, reinterpret_cast<struct sockaddr *>(&ss), len) != 0 || listen(fd, SOMAXCONN) != 0) {
    snprintf(err, errlen, "cannot listen on %s%s%s:%d: %s", ss.ss_family == AF_INET6 ? "[" : "", addr,
             ss.ss_family == AF_INET6 ? "]" : "", port, strerror(errno));
    close(fd);
    return TP_EIO;
  }
  *out = fd;
  return 0;
}

/* The TLS port's context: certificate, key, non-downgrading BCP 195 profile, the client check. */
int tls_setup(struct scp *s, char *err, size_t errlen)
{
  const struct cfg *cfg = s->cfg;
  DcmTLSTransportLayer *t = new DcmTLSTransportLayer(NET_ACCEPTOR, NULL, OFTrue);
  s->tls = t;
  OFCondition c;
  if (!*t) {
    snprintf(err, errlen, "dicom_tls_port: cannot create the TLS context");
    return TP_EINTERNAL;
  }
  if ((c = t->setPrivateKeyFile(cfg->dicom_tls_key, DCF_Filetype_PEM)).bad()) {
    snprintf(err, errlen, "dicom_tls_key: cannot load %s: %s", cfg->dicom_tls_key, cond_text(c));
    return TP_ECONFIG;
  }
  if ((c = t->setCertificateFile(cfg->dicom_tls_cert, DCF_Filetype_PEM)).bad()) {
    snprintf(err, errlen, "dicom_tls_cert: cannot load %s: %s", cfg->dicom_tls_cert, cond_text(c));
    return TP_ECONFIG;
  }
  if (!t->checkPrivateKeyMatchesCertificate()) {
    snprintf(err, errlen, "dicom_tls_key %s does not match dicom_tls_cert %s", cfg->dicom_tls_key, cfg->dicom_tls_cert);
    return TP_ECONFIG;
  }
  if ((c = t->setTLSProfile(TSP_Profile_BCP195_ND)).bad() || (c = t->activateCipherSuites()).bad()) {
    snprintf(err, errlen, "dicom_tls_port: cannot set the non-downgrading BCP 195 TLS profile: %s", cond_text(c));
    return TP_EINTERNAL;
  }
  if (*cfg->dicom_tls_ca) {
    if ((c = t->addTrustedCertificateFile(cfg->dicom_tls_ca, DCF_Filetype_PEM)).bad()) {
      snprintf(err, errlen, "dicom_tls_ca: cannot load %s: %s", cfg->dicom_tls_ca, cond_text(c));
      return TP_ECONFIG;
    }
    t->setCertificateVerification(DCV_requireCertificate);
  } else {
    t->setCertificateVerification(DCV_ignoreCertificate);
  }
  return 0;
}

/* The allow-list's host names, with what each resolved to at start-up. */
void log_callers(const struct cfg *cfg)
{
  for (size_t i = 0; i < cfg->n_allowed; i++) {
    const struct cfg_caller *e = &cfg->allowed[i];
    if (!e->is_name) continue;
    char list[CFG_CALLER_ADDRS * (INET6_ADDRSTRLEN + 1)] = "";
    for (int j = 0; j < e->n_addrs; j++) {
      char a[INET6_ADDRSTRLEN];
      const unsigned char *b = e->addrs[j].addr;
      static const unsigned char mapped[12] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xff, 0xff};
      if (memcmp(b, mapped, 12) == 0) inet_ntop(AF_INET, b + 12, a, sizeof a);
      else inet_ntop(AF_INET6, b, a, sizeof a);
      snprintf(list + strlen(list), sizeof list - strlen(list), "%s%s", j ? " " : "", a);
    }
    log_info("scp", "allowed caller aet=%s host=%s resolved=\"%s\"", e->aet, e->host, list);
  }
}

void scp_free(struct scp *s)
{
  for (int i = 0; i < s->n_lfd; i++) close(s->lfd[i]);
  if (s->net) ASC_dropNetwork(&s->net);
  delete s->layer;
  delete s->tls;
  free(s->slots);
  pthread_mutex_destroy(&s->mu);
  pthread_mutex_destroy(&s->hand_mu);
  pthread_cond_destroy(&s->cv);
  delete s;
}

}  // namespace

extern "C" int scp_start(const struct cfg *cfg, struct ingest *g, struct scp **out, char *err, size_t errlen)
{
  *out = NULL;
  if (!dcmDataDict.isDictionaryLoaded()) {
    snprintf(err, errlen, "the DICOM data dictionary is not loaded (check DCMDICTPATH)");
    return TP_EINTERNAL;
  }
  /* DCMTK's own logging: only its errors, to stderr (ours carry the context) */
  OFLog::configure(cfg->log_level == LOGL_DEBUG ? OFLogger::WARN_LOG_LEVEL : OFLogger::FATAL_LOG_LEVEL);
  setenv("TCP_NODELAY", "1", 1);
  dcmDisableGethostbyaddr.set(OFTrue);
  dcmSocketReceiveTimeout.set(cfg->association_timeout_s);
  dcmSocketSendTimeout.set(cfg->association_timeout_s);
  /* DCMTK answers non-conformant A-ASSOCIATE-RQ items leniently; keep its defaults otherwise */

  struct scp *s = new scp();
  s->cfg = cfg;
  s->g = g;
  s->stop.store(0);
  s->seq.store(0);
  for (int i = 0; i < SCP_LISTENERS; i++) s->lfd[i] = -1;
  /* DCMTK 3.6.7 refuses to receive PDUs above ASC_MAXIMUMPDUSIZE (128 KiB, "we only handle
   * this big"): a larger configured value is clamped to it */
  s->max_pdu = cfg->max_pdu > ASC_MAXIMUMPDUSIZE ? ASC_MAXIMUMPDUSIZE : cfg->max_pdu;
  pthread_mutex_init(&s->mu, NULL);
  pthread_mutex_init(&s->hand_mu, NULL);
  pthread_cond_init(&s->cv, NULL);
  s->n_slots = cfg->max_associations + SCP_REJECTORS;
  s->slots = static_cast<struct slot *>(calloc((size_t)s->n_slots, sizeof(struct slot)));
  s->layer = new handoff_layer();
  int rc = TP_EIO;
  OFCondition cond;
  if (!s->slots) { rc = TP_ENOMEM; goto fail; }
  /* a network without DCMTK's listening socket (it would bind 0.0.0.0:port, IPv4 only): dcmnet
   * skips creating one while an external socket is set (inetd mode); ours are below */
  dcmExternalSocketHandle.set(INT_MAX);
  cond = ASC_initializeNetwork(NET_ACCEPTOR, cfg->dicom_port, cfg->association_request_timeout_s, &s->net);
  dcmExternalSocketHandle.set(-1);
  if (cond.bad()) {
    snprintf(err, errlen, "cannot create the DICOM network: %s", cond_text(cond));
    goto fail;
  }
  if ((cond = ASC_setTransportLayer(s->net, s->layer, 0)).bad()) {
    snprintf(err, errlen, "cannot set the DICOM transport layer: %s", cond_text(cond));
    goto fail;
  }
  if ((rc = listen_on(cfg->dicom_bind, cfg->dicom_port, &s->lfd[s->n_lfd], err, errlen)) != 0) goto fail;
  s->n_lfd++;
  if (cfg->dicom_tls_port) {
    if ((rc = tls_setup(s, err, errlen)) != 0) goto fail;
    if ((rc = listen_on(cfg->dicom_bind, cfg->dicom_tls_port, &s->lfd[s->n_lfd], err, errlen)) != 0) goto fail;
    s->n_lfd++;
  } 
  if (pthread_create(&s->acceptor, NULL, acceptor_main, s) != 0) {
    snprintf(err, errlen, "cannot start the DICOM acceptor thread");
    rc = TP_EINTERNAL;
    goto fail;
  }
  s->have_acceptor = 1;
  log_callers(cfg);
  log_info("scp", "listening aet=%s bind=%s port=%d tls_port=%d%s max_associations=%d per_peer=%d request_timeout_s=%d "
           "max_pdu=%ld%s", cfg->aet, cfg->dicom_bind, cfg->dicom_port, cfg->dicom_tls_port,
           cfg->dicom_tls_port ? (*cfg->dicom_tls_ca ? " tls_client_cert=required" : " tls_client_cert=none") : "",
           cfg->max_associations, cfg->max_associations_per_peer, cfg->association_request_timeout_s, s->max_pdu,
           s->max_pdu < cfg->max_pdu ? " (clamped to DCMTK's limit)" : "");
  *out = s;
  return 0;
fail:
  scp_free(s);
  return rc;
}

extern "C" int scp_active(struct scp *s)
{
  pthread_mutex_lock(&s->mu);
  int n = s->n_assoc;
  pthread_mutex_unlock(&s->mu);
  return n;
}

static int threads_alive(struct scp *s)
{
  pthread_mutex_lock(&s->mu);
  int n = s->n_active;
  pthread_mutex_unlock(&s->mu);
  return n;
}

static void wait_active(struct scp *s, int seconds)
{
  struct timespec until;
  clock_gettime(CLOCK_REALTIME, &until);
  until.tv_sec += seconds;
  pthread_mutex_lock(&s->mu);
  while (s->n_active > 0)
    if (pthread_cond_timedwait(&s->cv, &s->mu, &until) == ETIMEDOUT) break;
  pthread_mutex_unlock(&s->mu);
}

extern "C" int scp_stop(struct scp *s, int grace_s)
{
  if (!s) return 0;
  s->stop.store(1);
  if (s->have_acceptor) pthread_join(s->acceptor, NULL);
  s->have_acceptor = 0;
  for (int i = 0; i < s->n_lfd; i++) close(s->lfd[i]);
  s->n_lfd = 0;
  int n = threads_alive(s);
  if (n > 0) {
    log_info("scp", "stopped accepting; waiting for associations in flight active=%d grace_s=%d", n, grace_s);
    wait_active(s, grace_s);
  }
  n = threads_alive(s);
  if (n > 0) {
    log_warn("scp", "grace period over, aborting associations active=%d", n);
    pthread_mutex_lock(&s->mu);
    for (int i = 0; i < s->n_slots; i++)
      if (s->slots[i].used && s->slots[i].fd >= 0) shutdown(s->slots[i].fd, SHUT_RDWR);
    pthread_mutex_unlock(&s->mu);
    wait_active(s, 10);
  }
  if ((n = threads_alive(s)) > 0) {
    /* a thread is stuck beyond reach: leave the shared state allocated for it */
    log_error("scp", "associations did not end after abort active=%d", n);
    return n;
  }
  scp_free(s);
  return 0;
}
