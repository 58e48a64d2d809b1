/* ingest: the policy applied to each received instance, in plain C so that it is tested
 * without a network. The DICOM adapter (scp.cc) extracts the attributes into struct
 * ingest_attrs, asks ingest_check whether to accept, writes the dataset to a tmp file, and
 * hands it to ingest_commit, which seals, deduplicates, places and indexes it. The DIMSE
 * status to answer and its ErrorComment come back in struct ingest_result. */
#ifndef INGEST_H
#define INGEST_H

#include <stddef.h>
#include <stdint.h>

#include "idx.h"
#include "store.h"

/* DIMSE C-STORE statuses used (PS3.4 B.2.3, PS3.7 C). */
#define INGEST_SUCCESS        0x0000u
#define INGEST_OUT_OF_RES     0xA700u  /* Refused: out of resources */
#define INGEST_MISMATCH       0xA900u  /* Error: data set does not match SOP class */
#define INGEST_CANNOT_PROCESS 0xC000u  /* Error: cannot understand */
#define INGEST_PROC_FAILURE   0x0110u  /* Processing failure (internal errors) */

/* The attributes the policy needs. Strings are borrowed; NULL or "" means absent. */
struct ingest_attrs {
  const char *cmd_sop_class, *cmd_sop_uid;  /* from the C-STORE-RQ */
  const char *sop_class, *sop_uid, *study_uid, *series_uid;  /* from the dataset */
  const char *transfer_syntax_uid;          /* as received (the accepted presentation context) */
  const char *patient_id, *patient_name, *study_date, *study_description, *accession_number;
  const char *modality, *series_description, *image_position;
  const char *pixel_spacing, *image_orientation;  /* (0028,0030), (0020,0037) as "a\b..." */
  int has_series_number; long series_number;
  int has_instance_number; long instance_number;
  long rows, columns, samples_per_pixel, bits_allocated, frames;  /* 0 = absent */
  int has_pixel_data;     /* (7FE0,0010) present */
  int pixel_encapsulated; /* compressed (fragments): its length is not checked */
  uint64_t pixel_length;  /* bytes of native pixel data */
  int64_t dataset_bytes;  /* estimated size of the file to be written (free-space rule) */
  /* the study's urgency and requested time for the scheduler, as written (NULL/"" = absent):
   * Requested Procedure Priority (0040,1003), Scheduled Procedure Step Start Date and Time
   * (0040,0002/0003) (from the Request Attributes Sequence (0040,0275) or the top level),
   * Timezone Offset From UTC (0008,0201); dimse_high: the C-STORE's Priority (0000,0700) is HIGH
   * (used only when the dataset has no priority). Read into the series row by ingest_commit*:
   * an unknown priority is none, an unreadable date/time is ignored with a log line. */
  const char *priority, *want_date, *want_time, *tz_offset;
  int dimse_high;
};

enum ingest_outcome {
  INGEST_REFUSED = 0,  /* status is a failure; nothing stored */
  INGEST_STORED,       /* a new instance */
  INGEST_DUP_SAME,     /* identical to the stored one: nothing changed */
  INGEST_DUP_KEPT,     /* different content, the first one is kept (duplicates=keep) */
  INGEST_REPLACED      /* different content replaced the stored one (duplicates=replace) */
};

struct ingest_result {
  unsigned status;           /* DIMSE status */
  char comment[65];          /* ErrorComment (LO: at most 64 characters); "" on success */
  enum ingest_outcome outcome;
  char path[STORE_PATH_MAX]; /* relative path of the stored file (on success) */
};

struct ingest_opts {
  int64_t min_free_mb;  /* refuse below this much free space */
  int replace;          /* duplicates: 0 keep, 1 replace */
};

struct ingest;

/* idx and store are borrowed and must outlive the ingest. */
int ingest_new(struct idx *ix, struct store *st, const struct ingest_opts *o, struct ingest **out);
void ingest_free(struct ingest *g);  /* NULL is a no-op */
/* Validation before anything is written: UIDs, dataset vs command, pixel length, free space.
 * Returns 0 if the instance may be stored (res->status = success), else a TP_E* code with
 * res filled with the refusal. Thread-safe. */
int ingest_check(struct ingest *g, const struct ingest_attrs *a, struct ingest_result *res);
/* The free-space rule alone, for a receiver that checks before the dataset arrives: 0 if at
 * least min_free_mb would remain after bytes more are written (bytes may be 0), else TP_ENOSPC
 * (or TP_EIO) with res filled with the 0xA700 refusal. Thread-safe. */
int ingest_check_space(struct ingest *g, int64_t bytes, struct ingest_result *res);
/* Stores a checked instance whose file is at tmp_path (written by the caller under the
 * store's tmp directory). Always consumes tmp_path: it is either moved into place or removed.
 * Returns 0 with res->status success, or a TP_E* code with a failure status. Thread-safe;
 * instances with the same SOP Instance UID are serialised. */
int ingest_commit(struct ingest *g, const struct ingest_attrs *a, const char *tmp_path, struct ingest_result *res);
/* ingest_commit for a file sealed by a store_writer (size and hash of its bytes; closed, NOT
 * fsynced: this call orders the fsyncs, see ingest.c DESIGN). Always consumes tmp_path. */
int ingest_commit_sealed(struct ingest *g, const struct ingest_attrs *a, const char *tmp_path, int64_t size,
                         const char *hash, struct ingest_result *res);
/* ingest_commit_sealed for a file closed by store_writer_close, not yet durable: after the
 * rename into place, store_syncfs(sync_fd) makes its data and name durable (one syncfs instead
 * of an fsync of the file and of its directory), then the row is committed. Always consumes
 * tmp_path and sync_fd. */
int ingest_commit_unsynced(struct ingest *g, const struct ingest_attrs *a, const char *tmp_path, int64_t size,
                           const char *hash, int sync_fd, struct ingest_result *r);
/* A new store_writer under the store's tmp directory (see store.h store_writer_open). */
int ingest_open_writer(struct ingest *g, int need_sync_fd, struct store_writer **out, char *path, size_t n);
/* A fresh path under the store's tmp directory for the caller to write the instance to. */
int ingest_tmp_path(struct ingest *g, char *buf, size_t n);
/* The expected native pixel data length in bytes for the attributes (0 if not computable). */
uint64_t ingest_expected_pixel_bytes(const struct ingest_attrs *a);

#endif
