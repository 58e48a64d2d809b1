/* scp: DCMTK adapter for the DICOM listener (see scp.h). All DCMTK use of the server is in
 * this file; the policy it applies lives in ingest.c, in plain C.
 *
 * DESIGN.
 * - Threads: SCP_ACCEPTORS acceptor threads (ASC_receiveAssociation on the shared network), one
 *   thread per association up to max_associations. DCMTK reads the A-ASSOCIATE-RQ inside
 *   ASC_receiveAssociation, so a peer that connects and then sends nothing holds its acceptor
 *   for the ARTIM timeout; with several acceptors the others keep accepting meanwhile. The
 *   listening socket is non-blocking, so acceptors that lose the race for a connection return
 *   at once instead of blocking in accept(2). DCMTK's association calls are blocking; nothing
 *   here runs on the libuv loop.
 * - TCP_NODELAY: DCMTK 3.6.7 sets it on each accepted socket when the environment variable
 *   TCP_NODELAY is non-zero (dul.cc, "DUL: disabling Nagle algorithm as requested at runtime");
 *   scp_start sets it before the network is created. Without it, Nagle's algorithm and the
 *   peer's delayed ACK stall every C-STORE response by ~40 ms.
 * - Reverse DNS is disabled (dcmDisableGethostbyaddr): the allow-list matches numeric
 *   addresses and a slow resolver must not stall the acceptor.
 * - Bind address: DCMTK 3.6.7 only listens on INADDR_ANY, so for another address the
 *   network's listening socket is replaced by one bound to it (PRIVATE_NETWORKKEY, dulstruc.h).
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
 * - Stop: the acceptor polls a flag every second; associations in flight may finish within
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
#include "dcmtk/dcmnet/dulstruc.h"
#include "dcmtk/oflog/oflog.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <atomic>

#define SCP_ACCEPTORS 4

namespace {

struct slot {
  int used;            /* a thread owns this slot */
  int fd;              /* its socket (for shutdown at stop), -1 when closing */
};

}  // namespace

struct scp {
  const struct cfg *cfg;
  struct ingest *g;
  T_ASC_Network *net;
  long max_pdu;
  pthread_t acceptor[SCP_ACCEPTORS];
  int n_acceptors;
  std::atomic<int> stop;
  pthread_mutex_t mu;
  pthread_cond_t cv;   /* signalled when an association ends */
  int n_active;
  struct slot *slots;
  std::atomic<unsigned long> seq;  /* association numbers for the log */
};

namespace {

/* DcmTransportConnection::getSocket is protected; a pointer to member named through a derived
 * class is the standard-conforming way to read it (never instantiated). */
struct fd_peek : public DcmTransportConnection {
  static int of(DcmTransportConnection *c)
  {
    DcmNativeSocketType (DcmTransportConnection::*get)() = &fd_peek::getSocket;
    return c ? (int)(c->*get)() : -1;
  }
};

struct conn {
  struct scp *s;
  T_ASC_Association *assoc;
  int fd;              /* the association's socket (TCP_QUICKACK) */
  int slot;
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
  s->n_active--;
  metrics_assoc_closed();
  pthread_cond_broadcast(&s->cv);
  pthread_mutex_unlock(&s->mu);
}

void *assoc_main(void *arg)
{
  struct conn *c = static_cast<struct conn *>(arg);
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
  log_info("scp", "association accepted assoc=%lu calling=%s peer=%s contexts=%d", c->id, c->calling,
           c->peer, n_acc);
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
  end_slot(c);
  delete c;
  return NULL;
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

void strip_port(char *addr)
{
  char *colon = strrchr(addr, ':');
  if (colon && !strchr(colon + 1, '.') && strchr(addr, '.')) *colon = 0;
}

void *acceptor_main(void *arg)
{
  struct scp *s = static_cast<struct scp *>(arg);
  while (!s->stop.load()) {
    if (!ASC_associationWaiting(s->net, 1)) continue;
    if (s->stop.load()) break;
    T_ASC_Association *assoc = NULL;
    OFCondition cond = ASC_receiveAssociation(s->net, &assoc, s->max_pdu, NULL, NULL, OFFalse, DUL_NOBLOCK, 1);
    if (cond.bad()) {
      if (cond != DUL_NOASSOCIATIONREQUEST)
        log_warn("scp", "association request failed error=\"%s\"", cond_text(cond));
      if (assoc) {
        ASC_dropAssociation(assoc);
        ASC_destroyAssociation(&assoc);
      }
      continue;
    }
    unsigned long id = s->seq.fetch_add(1) + 1;
    char calling[17] = "", called[17] = "", peer[64] = "";
    ASC_getAPTitles(assoc->params, calling, sizeof calling, called, sizeof called, NULL, 0);
    ASC_getPresentationAddresses(assoc->params, peer, sizeof peer, NULL, 0);
    strip_port(peer);
    if (!aet_equal(called, s->cfg->aet)) {
      /* a PACS configured with another node's title is misrouted: say so at once (PS3.8 9.3.4:
       * called AE title not recognized) rather than store studies meant for someone else */
      log_warn("scp", "association rejected assoc=%lu calling=%s called=\"%s\" peer=%s reason=\"called AE title is not %s\"",
               id, calling, called, peer, s->cfg->aet);
      reject(assoc, ASC_RESULT_REJECTEDPERMANENT, ASC_SOURCE_SERVICEUSER, ASC_REASON_SU_CALLEDAETITLENOTRECOGNIZED);
      metrics_assoc_rejected("called_ae");
      ASC_dropAssociation(assoc);
      ASC_destroyAssociation(&assoc);
      continue;
    }
    if (!cfg_caller_allowed(s->cfg, calling, peer)) {
      log_warn("scp", "association rejected assoc=%lu calling=%s peer=%s reason=\"caller not in allowed_callers\"",
               id, calling, peer);
      reject(assoc, ASC_RESULT_REJECTEDPERMANENT, ASC_SOURCE_SERVICEUSER, ASC_REASON_SU_CALLINGAETITLENOTRECOGNIZED);
      metrics_assoc_rejected("caller");
      ASC_dropAssociation(assoc);
      ASC_destroyAssociation(&assoc);
      continue;
    }
    int slot = -1;
    pthread_mutex_lock(&s->mu);
    if (s->n_active < s->cfg->max_associations) {
      for (int i = 0; i < s->cfg->max_associations; i++)
        if (!s->slots[i].used) { slot = i; break; }
    }
    if (slot >= 0) {
      s->slots[slot].used = 1;
      DcmTransportConnection *tc = DUL_getTransportConnection(assoc->DULassociation);
      s->slots[slot].fd = fd_peek::of(tc);
      s->n_active++;
      metrics_assoc_opened();
    }
    pthread_mutex_unlock(&s->mu);
    if (slot < 0) {
      log_warn("scp", "association rejected assoc=%lu calling=%s peer=%s reason=\"max_associations (%d) reached\"",
               id, calling, peer, s->cfg->max_associations);
      reject(assoc, ASC_RESULT_REJECTEDTRANSIENT, ASC_SOURCE_SERVICEPROVIDER_PRESENTATION_RELATED,
             ASC_REASON_SP_PRES_LOCALLIMITEXCEEDED);
      metrics_assoc_rejected("limit");
      ASC_dropAssociation(assoc);
      ASC_destroyAssociation(&assoc);
      continue;
    }
    struct conn *c = new conn();
    c->s = s;
    c->assoc = assoc;
    c->slot = slot;
    c->fd = fd_peek::of(DUL_getTransportConnection(assoc->DULassociation));
    c->id = id;
    snprintf(c->calling, sizeof c->calling, "%s", calling);
    snprintf(c->peer, sizeof c->peer, "%s", peer);
    pthread_t th;
    pthread_attr_t at;
    pthread_attr_init(&at);
    pthread_attr_setdetachstate(&at, PTHREAD_CREATE_DETACHED);
    if (pthread_create(&th, &at, assoc_main, c) != 0) {
      log_error("scp", "cannot start association thread assoc=%lu", id);
      metrics_assoc_rejected("thread");
      reject(assoc, ASC_RESULT_REJECTEDTRANSIENT, ASC_SOURCE_SERVICEPROVIDER_PRESENTATION_RELATED,
             ASC_REASON_SP_PRES_LOCALLIMITEXCEEDED);
      ASC_dropAssociation(assoc);
      ASC_destroyAssociation(&assoc);
      release_slot(c);
      end_slot(c);
      delete c;
    }
    pthread_attr_destroy(&at);
  }
  return NULL;
}

/* Replaces DCMTK's INADDR_ANY listening socket by one bound to addr (see DESIGN). */
int rebind(T_ASC_Network *net, const char *addr, int port, char *err, size_t errlen)
{
  PRIVATE_NETWORKKEY *nk = reinterpret_cast<PRIVATE_NETWORKKEY *>(net->network);
  struct sockaddr_in sa;
  memset(&sa, 0, sizeof sa);
  sa.sin_family = AF_INET;
  sa.sin_port = htons((uint16_t)port);
  if (inet_pton(AF_INET, addr, &sa.sin_addr) != 1) {
    snprintf(err, errlen, "bind: bad address %s", addr);
    return TP_ECONFIG;
  }
  int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) { snprintf(err, errlen, "socket: %s", strerror(errno)); return TP_EIO; }
  int one = 1;
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  close(nk->networkSpecific.TCP.listenSocket);
  nk->networkSpecific.TCP.listenSocket = fd;
  if (bind(fd, reinterpret_cast<struct sockaddr *>(&sa), sizeof sa) != 0 || listen(fd, 128) != 0) {
    snprintf(err, errlen, "cannot listen on %s:%d: %s", addr, port, strerror(errno));
    return TP_EIO;
  }
  return 0;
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
  /* DCMTK 3.6.7 refuses to receive PDUs above ASC_MAXIMUMPDUSIZE (128 KiB, "we only handle
   * this big"): a larger configured value is clamped to it */
  s->max_pdu = cfg->max_pdu > ASC_MAXIMUMPDUSIZE ? ASC_MAXIMUMPDUSIZE : cfg->max_pdu;
  pthread_mutex_init(&s->mu, NULL);
  pthread_cond_init(&s->cv, NULL);
  s->slots = static_cast<struct slot *>(calloc((size_t)cfg->max_associations, sizeof(struct slot)));
  int rc = TP_EIO;
  /* ARTIM: how long a new connection may take to send its A-ASSOCIATE-RQ */
  int artim = cfg->association_timeout_s < 10 ? cfg->association_timeout_s : 10;
  OFCondition cond;
  if (!s->slots) { rc = TP_ENOMEM; goto fail; }
  cond = ASC_initializeNetwork(NET_ACCEPTOR, cfg->dicom_port, artim, &s->net);
  if (cond.bad()) {
    snprintf(err, errlen, "cannot listen on port %d: %s", cfg->dicom_port, cond_text(cond));
    goto fail;
  }
  if (strcmp(cfg->dicom_bind, "0.0.0.0") != 0 && (rc = rebind(s->net, cfg->dicom_bind, cfg->dicom_port, err, errlen)))
    goto fail;
  {
    PRIVATE_NETWORKKEY *nk = reinterpret_cast<PRIVATE_NETWORKKEY *>(s->net->network);
    int lfd = (int)nk->networkSpecific.TCP.listenSocket;
    int fl = fcntl(lfd, F_GETFL);
    if (fl < 0 || fcntl(lfd, F_SETFL, fl | O_NONBLOCK) != 0) {
      snprintf(err, errlen, "cannot make the listening socket non-blocking: %s", strerror(errno));
      goto fail;
    }
  }
  for (int i = 0; i < SCP_ACCEPTORS; i++) {
    if (pthread_create(&s->acceptor[i], NULL, acceptor_main, s) != 0) {
      s->stop.store(1);
      for (int j = 0; j < s->n_acceptors; j++) pthread_join(s->acceptor[j], NULL);
      rc = TP_EINTERNAL;
      goto fail;
    }
    s->n_acceptors++;
  }
  log_info("scp", "listening aet=%s bind=%s port=%d max_associations=%d max_pdu=%ld%s", cfg->aet, cfg->dicom_bind,
           cfg->dicom_port, cfg->max_associations, s->max_pdu,
           s->max_pdu < cfg->max_pdu ? " (clamped to DCMTK's limit)" : "");
  *out = s;
  return 0;
fail:
  if (s->net) ASC_dropNetwork(&s->net);
  free(s->slots);
  pthread_mutex_destroy(&s->mu);
  pthread_cond_destroy(&s->cv);
  delete s;
  return rc;
}

extern "C" int scp_active(struct scp *s)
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
  for (int i = 0; i < s->n_acceptors; i++) pthread_join(s->acceptor[i], NULL);
  int n = scp_active(s);
  if (n > 0) {
    log_info("scp", "stopped accepting; waiting for associations in flight active=%d grace_s=%d", n, grace_s);
    wait_active(s, grace_s);
  }
  n = scp_active(s);
  if (n > 0) {
    log_warn("scp", "grace period over, aborting associations active=%d", n);
    pthread_mutex_lock(&s->mu);
    for (int i = 0; i < s->cfg->max_associations; i++)
      if (s->slots[i].used && s->slots[i].fd >= 0) shutdown(s->slots[i].fd, SHUT_RDWR);
    pthread_mutex_unlock(&s->mu);
    wait_active(s, 10);
  }
  if ((n = scp_active(s)) > 0) {
    /* a thread is stuck beyond reach: leave the shared state allocated for it */
    log_error("scp", "associations did not end after abort active=%d", n);
    return n;
  }
  ASC_dropNetwork(&s->net);
  free(s->slots);
  pthread_mutex_destroy(&s->mu);
  pthread_cond_destroy(&s->cv);
  delete s;
  return 0;
}
