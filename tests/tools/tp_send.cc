// tp_send: a small DCMTK C-STORE client for what storescu cannot send (test tool, not project code).
//
// The ingestion tests need to send things a well-behaved sender never would: files whose SOP Class
// and Instance UIDs are empty (storescu refuses to send them), a C-STORE command whose SOP Instance
// differs from the dataset's, a peer that vanishes half-way through a dataset, or one that stalls.
// tp_send sends every FILE on ONE association, each in its own transfer syntax (one presentation
// context per (SOP Class, transfer syntax) pair, proposing only that syntax, so the dataset goes on
// the wire exactly as it was read), and prints one line per file:
//
//   FILE STATUS=0xNNNN COMMENT=<ErrorComment of the response, or empty>
//   FILE STATUS=NONE ERROR=<why nothing came back>      (the association is gone; tp_send stops)
//   FILE TRUNCATED AFTER=<bytes>                         (--truncate-after: the process exits here)
//
// Usage: tp_send [GLOBAL OPTIONS] HOST PORT [[FILE OPTIONS] FILE]...
//   global:   -aet TITLE (TP_SEND), -aec TITLE (TETRAPACS), --max-pdu BYTES (16384),
//             --timeout S (30, DIMSE and ACSE), --idle S (sleep after the association is up),
//             --stall-s S (5, how long --stall-after sleeps)
//   per file (apply to the next FILE only; given before HOST PORT they apply to every file):
//             --sop-class UID   C-STORE Affected SOP Class (and the presentation context) to use
//             --sop-inst UID    C-STORE Affected SOP Instance to use (the dataset is not changed)
//             --truncate-after BYTES  after BYTES of the dataset were sent, exit at once: the
//                               kernel closes the socket, the server sees a peer vanish mid-instance
//             --stall-after BYTES     after BYTES of the dataset were sent, sleep --stall-s once
//             --priority low|medium|high  the C-STORE's Priority (0000,0700) (default medium, as
//                               storescu sends: it has no option for it)
// With no FILE, tp_send sends one C-ECHO (after --idle) and prints `ECHO STATUS=...`.
// Exit: 0 the association ran to its release; 1 usage or local error; 2 association rejected
// (prints `ASSOCIATION REJECTED: reason`) or refused; 3 association lost mid-way; 4 truncated.
#include "dcmtk/config/osconfig.h"
#include "dcmtk/dcmdata/dcdeftag.h"
#include "dcmtk/dcmdata/dcfilefo.h"
#include "dcmtk/dcmdata/dcmetinf.h"
#include "dcmtk/dcmdata/dcuid.h"
#include "dcmtk/dcmdata/dcxfer.h"
#include "dcmtk/dcmnet/assoc.h"
#include "dcmtk/dcmnet/dimse.h"
#include "dcmtk/dcmnet/diutil.h"
#include "dcmtk/oflog/oflog.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <unistd.h>
#include <utility>
#include <vector>

namespace {

struct file_opts {
  std::string sop_class, sop_inst;
  long truncate_after = -1, stall_after = -1;
  T_DIMSE_Priority priority = DIMSE_PRIORITY_MEDIUM;
};

struct item {
  std::string path;
  file_opts o;
  DcmFileFormat ff;
  std::string sop_class, sop_inst, ts;
  T_ASC_PresentationContextID pcid = 0;
  bool loaded = false;
};

struct progress_state {
  const item *it;
  int stall_s;
  bool stalled;
};

void usage() {
  fprintf(stderr, "usage: tp_send [-aet A] [-aec C] [--max-pdu N] [--timeout S] [--idle S] [--stall-s S]\n"
                  "               [--sop-class UID] [--sop-inst UID] [--truncate-after BYTES]\n"
                  "               [--stall-after BYTES] [--priority low|medium|high]\n"
                  "               HOST PORT [[per-file options] FILE]...\n");
  exit(1);
}

// Called by DIMSE_storeUser as the dataset goes out (once per PDV fragment).
void on_progress(void *data, T_DIMSE_StoreProgress *p, T_DIMSE_C_StoreRQ *) {
  progress_state *st = static_cast<progress_state *>(data);
  if (p->state != DIMSE_StoreProgressing && p->state != DIMSE_StoreEnd) return;
  if (st->it->o.truncate_after >= 0 && p->progressBytes >= st->it->o.truncate_after) {
    printf("%s TRUNCATED AFTER=%ld\n", st->it->path.c_str(), p->progressBytes);
    fflush(stdout);
    _exit(4);  // no release, no abort: the peer simply vanishes
  }
  if (!st->stalled && st->it->o.stall_after >= 0 && p->progressBytes >= st->it->o.stall_after) {
    st->stalled = true;
    printf("%s STALLED AFTER=%ld FOR=%ds\n", st->it->path.c_str(), p->progressBytes, st->stall_s);
    fflush(stdout);
    sleep(static_cast<unsigned>(st->stall_s));
  }
}

std::string get_str(DcmItem *ds, const DcmTagKey &k) {
  OFString v;
  if (ds && ds->findAndGetOFString(k, v).good()) return std::string(v.c_str());
  return std::string();
}

bool parse_file_opt(int &i, int argc, char **argv, file_opts &o) {
  std::string a = argv[i];
  auto need = [&]() -> const char * {
    if (i + 1 >= argc) usage();
    return argv[++i];
  };
  if (a == "--sop-class") o.sop_class = need();
  else if (a == "--sop-inst") o.sop_inst = need();
  else if (a == "--truncate-after") o.truncate_after = atol(need());
  else if (a == "--stall-after") o.stall_after = atol(need());
  else if (a == "--priority") {
    std::string p = need();
    if (p == "low") o.priority = DIMSE_PRIORITY_LOW;
    else if (p == "medium") o.priority = DIMSE_PRIORITY_MEDIUM;
    else if (p == "high") o.priority = DIMSE_PRIORITY_HIGH;
    else usage();
  } else return false;
  return true;
}

}  // namespace

int main(int argc, char **argv) {
  std::string aet = "TP_SEND", aec = "TETRAPACS", host, port;
  long max_pdu = ASC_DEFAULTMAXPDU;
  int timeout = 30, idle = 0, stall_s = 5;
  file_opts defaults;
  std::vector<item *> items;

  int i = 1;
  for (; i < argc; i++) {  // global options, then HOST PORT
    std::string a = argv[i];
    if (a.size() < 2 || a[0] != '-') break;
    if (parse_file_opt(i, argc, argv, defaults)) continue;
    if (i + 1 >= argc) usage();
    if (a == "-aet") aet = argv[++i];
    else if (a == "-aec") aec = argv[++i];
    else if (a == "--max-pdu") max_pdu = atol(argv[++i]);
    else if (a == "--timeout") timeout = atoi(argv[++i]);
    else if (a == "--idle") idle = atoi(argv[++i]);
    else if (a == "--stall-s") stall_s = atoi(argv[++i]);
    else usage();
  }
  if (i + 2 > argc) usage();
  host = argv[i++];
  port = argv[i++];
  file_opts next = defaults;
  for (; i < argc; i++) {
    if (argv[i][0] == '-' && argv[i][1] == '-') {
      if (!parse_file_opt(i, argc, argv, next)) usage();
      continue;
    }
    item *it = new item;
    it->path = argv[i];
    it->o = next;
    next = defaults;
    items.push_back(it);
  }

  OFLog::configure(OFLogger::ERROR_LOG_LEVEL);
  dcmConnectionTimeout.set(timeout);

  // Load every file first: the presentation contexts depend on their SOP Classes and syntaxes.
  std::map<std::pair<std::string, std::string>, T_ASC_PresentationContextID> pcs;
  T_ASC_PresentationContextID next_pc = 1;
  for (item *it : items) {
    OFCondition c = it->ff.loadFile(it->path.c_str());
    if (c.bad()) {
      fprintf(stderr, "tp_send: cannot read %s: %s\n", it->path.c_str(), c.text());
      return 1;
    }
    DcmDataset *ds = it->ff.getDataset();
    DcmMetaInfo *mi = it->ff.getMetaInfo();
    it->sop_class = !it->o.sop_class.empty() ? it->o.sop_class : get_str(ds, DCM_SOPClassUID);
    if (it->sop_class.empty()) it->sop_class = get_str(mi, DCM_MediaStorageSOPClassUID);
    it->sop_inst = !it->o.sop_inst.empty() ? it->o.sop_inst : get_str(ds, DCM_SOPInstanceUID);
    it->ts = DcmXfer(ds->getOriginalXfer()).getXferID();
    it->loaded = true;
    if (it->sop_class.empty()) continue;  // reported when its turn comes
    auto key = std::make_pair(it->sop_class, it->ts);
    if (!pcs.count(key)) {
      if (next_pc > 253) {
        fprintf(stderr, "tp_send: too many (SOP Class, transfer syntax) pairs\n");
        return 1;
      }
      pcs[key] = next_pc;
      next_pc += 2;
    }
    it->pcid = pcs[key];
  }

  T_ASC_Network *net = nullptr;
  T_ASC_Parameters *params = nullptr;
  T_ASC_Association *assoc = nullptr;
  OFCondition c = ASC_initializeNetwork(NET_REQUESTOR, 0, timeout, &net);
  if (c.bad()) {
    fprintf(stderr, "tp_send: network: %s\n", c.text());
    return 1;
  }
  c = ASC_createAssociationParameters(&params, max_pdu);
  if (c.bad()) {
    fprintf(stderr, "tp_send: parameters: %s\n", c.text());
    return 1;
  }
  ASC_setAPTitles(params, aet.c_str(), aec.c_str(), nullptr);
  std::string peer = host + ":" + port;
  ASC_setPresentationAddresses(params, "localhost", peer.c_str());
  const char *verif_ts[] = {UID_LittleEndianImplicitTransferSyntax};
  T_ASC_PresentationContextID echo_pc = next_pc;
  ASC_addPresentationContext(params, echo_pc, UID_VerificationSOPClass, verif_ts, 1);
  for (const auto &kv : pcs) {
    const char *ts[] = {kv.first.second.c_str()};
    c = ASC_addPresentationContext(params, kv.second, kv.first.first.c_str(), ts, 1);
    if (c.bad()) {
      fprintf(stderr, "tp_send: presentation context: %s\n", c.text());
      return 1;
    }
  }

  c = ASC_requestAssociation(net, params, &assoc);
  if (c.bad()) {
    if (c == DUL_ASSOCIATIONREJECTED) {
      T_ASC_RejectParameters rej;
      OFString s;
      ASC_getRejectParameters(params, &rej);
      ASC_printRejectParameters(s, &rej);
      for (auto &ch : s) if (ch == '\n') ch = ' ';
      printf("ASSOCIATION REJECTED: %s\n", s.c_str());
    } else {
      printf("ASSOCIATION FAILED: %s\n", c.text());
    }
    return 2;
  }
  if (idle > 0) sleep(static_cast<unsigned>(idle));

  int rc = 0;
  if (items.empty()) {
    DIC_US status = 0;
    DcmDataset *detail = nullptr;
    c = DIMSE_echoUser(assoc, assoc->nextMsgID++, DIMSE_NONBLOCKING, timeout, &status, &detail);
    delete detail;
    if (c.good()) printf("ECHO STATUS=0x%04X\n", status);
    else {
      printf("ECHO STATUS=NONE ERROR=%s\n", c.text());
      rc = 3;
    }
  }
  for (item *it : items) {
    if (it->sop_class.empty() || it->sop_inst.empty()) {
      printf("%s STATUS=NONE ERROR=empty SOP Class/Instance: give --sop-class/--sop-inst\n",
             it->path.c_str());
      continue;
    }
    T_ASC_PresentationContext pc;
    if (ASC_findAcceptedPresentationContext(assoc->params, it->pcid, &pc).bad() ||
        pc.resultReason != ASC_P_ACCEPTANCE || it->ts != pc.acceptedTransferSyntax) {
      printf("%s STATUS=NONE ERROR=presentation context not accepted (%s, %s)\n", it->path.c_str(),
             it->sop_class.c_str(), it->ts.c_str());
      continue;
    }
    T_DIMSE_C_StoreRQ req;
    T_DIMSE_C_StoreRSP rsp;
    memset(&req, 0, sizeof req);
    memset(&rsp, 0, sizeof rsp);
    req.MessageID = assoc->nextMsgID++;
    OFStandard::strlcpy(req.AffectedSOPClassUID, it->sop_class.c_str(), sizeof req.AffectedSOPClassUID);
    OFStandard::strlcpy(req.AffectedSOPInstanceUID, it->sop_inst.c_str(),
                        sizeof req.AffectedSOPInstanceUID);
    req.DataSetType = DIMSE_DATASET_PRESENT;
    req.Priority = it->o.priority;
    progress_state st = {it, stall_s, false};
    DcmDataset *detail = nullptr;
    c = DIMSE_storeUser(assoc, it->pcid, &req, nullptr, it->ff.getDataset(), on_progress, &st,
                        DIMSE_NONBLOCKING, timeout, &rsp, &detail, nullptr, 0);
    if (c.bad()) {
      printf("%s STATUS=NONE ERROR=%s\n", it->path.c_str(), c.text());
      delete detail;
      rc = 3;
      break;
    }
    std::string comment = get_str(detail, DCM_ErrorComment);
    for (auto &ch : comment) if (ch == '\n' || ch == '\r') ch = ' ';
    printf("%s STATUS=0x%04X COMMENT=%s\n", it->path.c_str(), rsp.DimseStatus, comment.c_str());
    fflush(stdout);
    delete detail;
  }

  if (rc == 0) {
    c = ASC_releaseAssociation(assoc);
    if (c.bad()) {
      printf("RELEASE FAILED: %s\n", c.text());
      rc = 3;
    }
  } else {
    ASC_abortAssociation(assoc);
  }
  ASC_destroyAssociation(&assoc);
  ASC_dropNetwork(&net);
  for (item *it : items) delete it;
  return rc;
}
