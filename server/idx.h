/* idx: the index of stored instances, behind a small backend interface (struct idx_ops) so
 * that a PostgreSQL backend can be added without touching the listener or the ingest policy.
 * The SQLite backend is idx_sqlite.c (idx_sqlite_open).
 *
 * Writes (idx_put, idx_sweep, idx_set_file, idx_remove) are durable when they return 0: a
 * backend commits and flushes them before returning and may group the writes of concurrent
 * callers into one transaction. TP_EUNFLUSHED: the write was committed (readers see it) but its
 * flush to disk failed, so it may or may not survive a power loss; after that the backend
 * refuses every write but idx_remove (TP_EIO, idx_status says why) until it is reopened. Every
 * function is safe to call from any thread. */
#ifndef IDX_H
#define IDX_H

#include <stddef.h>
#include <stdint.h>

/* One instance to index. Strings are borrowed for the duration of the call; NULL = "". */
struct idx_instance {
  const char *patient_id, *patient_name;
  const char *study_uid, *study_date, *study_description, *accession_number;
  const char *series_uid, *modality, *series_description;
  int has_series_number; long series_number;
  const char *sop_uid, *sop_class_uid, *transfer_syntax_uid;
  int has_instance_number; long instance_number;
  const char *image_position;  /* "x\y\z" or NULL */
  const char *pixel_spacing;   /* (0028,0030) "row\column" mm, or NULL */
  const char *image_orientation;  /* (0020,0037) six numbers "a\b\c\d\e\f", or NULL */
  long rows, columns;          /* 0 = absent */
  const char *path;            /* relative to the data directory */
  int64_t size;
  const char *hash;            /* content hash, hex (XXH3-128, see store.h) */
  double received_at;          /* Unix seconds */
  const char *urgency;         /* the study's priority ("STAT", ... jobq_urgency_name), "" / NULL none */
  double wanted_at;            /* its requested time, Unix s; 0 none (both kept on the series row) */
};

enum idx_put_mode {
  IDX_PUT_NEW = 0,     /* a SOP Instance UID not yet indexed (TP_EEXIST if it is) */
  IDX_PUT_REPLACE = 1  /* the row of an indexed SOP Instance UID now describes this file */
};

/* What the index holds for one SOP Instance UID. */
struct idx_found {
  char hash[65];
  char path[4096];
  char series_uid[65];
};

struct idx_counts { int64_t patients, studies, series, instances; };

/* One series that became stable in a sweep. */
struct idx_stable { char series_uid[65]; int64_t instances; char modality[17]; double last_instance_at; };

/* What the index holds for one series (idx_series_get). */
struct idx_series {
  char series_uid[65], study_uid[65];
  char modality[17];
  int stable;                  /* 0 receiving, 1 stable */
  double last_instance_at;     /* Unix s */
  int64_t instances;
  char description[129];       /* (0008,103E), "" if absent (idx_series_get and idx_study_series) */
  int has_number; long number; /* (0020,0011) */
  char urgency[16];            /* the study's priority (jobq_urgency_name), "" none (idx_series_get only) */
  double wanted_at;            /* its requested time, Unix s, 0 none (idx_series_get only) */
};

/* ---- the read-only queries of the REST API (idx_query_studies ...) ---- */

/* A study query (GET /api/v1/studies). Each match string is NULL (no filter) or an SQL pattern
 * already translated from DICOM matching by the caller (api_studies.h): *_glob compared with
 * GLOB (case-sensitive), patient_name_like with LIKE ... ESCAPE '\' (ASCII case-insensitive).
 * Dates are "YYYYMMDD" or NULL (an open end); both NULL: no date filter. Every value is bound as
 * a parameter, never pasted into the SQL. */
struct idx_study_query {
  const char *patient_id_glob;
  const char *patient_name_like;
  const char *accession_glob;
  const char *modality_glob;     /* matches a study with at least one series of that modality */
  const char *date_from, *date_to;  /* inclusive */
  long limit, offset;
};

/* One study as listed (newest StudyDate first). */
struct idx_study {
  char study_uid[65];
  char patient_id[65], patient_name[325];
  char study_date[17], study_description[129], accession_number[65];
  char modalities[128];        /* distinct modalities of its series, "\"-separated, sorted */
  int64_t n_series, n_instances;
};

/* One instance of a series (idx_series_instances, idx_instance_get). */
struct idx_inst {
  char sop_uid[65];
  int has_instance_number; long instance_number;
  char image_position[96];     /* "" if absent */
  char pixel_spacing[64];      /* "" if absent (or a row of schema version < 5) */
  char image_orientation[160]; /* "" if absent */
  long rows, columns;          /* 0 = absent */
  int64_t size;
  char hash[65];
  double received_at;
  char path[512];              /* relative to the data directory */
  char series_uid[65];
};

typedef int (*idx_study_cb)(void *arg, const struct idx_study *s);
typedef int (*idx_series_cb)(void *arg, const struct idx_series *s);
typedef int (*idx_inst_cb)(void *arg, const struct idx_inst *in);

struct idx;

/* A row as listed by idx_each_since (borrowed for the callback's duration). */
struct idx_row { const char *sop_uid, *path, *hash; int64_t size; double received_at; };
typedef int (*idx_row_cb)(void *arg, const struct idx_row *row);

struct idx_ops {
  const char *name;
  int (*put)(struct idx *, const struct idx_instance *, enum idx_put_mode, int (*overlap)(void *), void *arg,
             int *overlap_rc, char *err, size_t errlen);
  int (*remove)(struct idx *, const char *sop_uid);
  int (*find)(struct idx *, const char *sop_uid, struct idx_found *out);
  int (*counts)(struct idx *, struct idx_counts *out);
  int (*sweep)(struct idx *, double now, double stable_age_s, struct idx_stable **out, size_t *n);
  int (*newest)(struct idx *, double *received_at);
  int (*each_since)(struct idx *, double since, long limit, idx_row_cb cb, void *arg);
  int (*set_file)(struct idx *, const char *sop_uid, int64_t size, const char *hash);
  int (*schema_from)(struct idx *);
  int (*status)(struct idx *, char *msg, size_t msglen);
  int (*series_get)(struct idx *, const char *series_uid, struct idx_series *out);
  int (*series_files)(struct idx *, const char *series_uid, int (*cb)(void *, const char *path), void *arg);
  int (*query_studies)(struct idx *, const struct idx_study_query *q, idx_study_cb cb, void *arg, int64_t *total);
  int (*study_get)(struct idx *, const char *study_uid, struct idx_study *out);
  int (*study_series)(struct idx *, const char *study_uid, idx_series_cb cb, void *arg);
  int (*series_instances)(struct idx *, const char *series_uid, long limit, long offset, idx_inst_cb cb, void *arg,
                          int64_t *total);
  int (*instance_get)(struct idx *, const char *sop_uid, struct idx_inst *out);
  int (*generation)(struct idx *, uint64_t *out);
  void (*close)(struct idx *);
};

/* Every backend's handle starts with this. */
struct idx { const struct idx_ops *ops; };

/* Indexes one instance; also upserts its patient, study and series, and sets the series to
 * 'receiving' with last_instance_at = received_at (a late instance reopens a stable series).
 * Returns when committed (durable). */
int idx_put(struct idx *ix, const struct idx_instance *in, enum idx_put_mode mode, char *err, size_t errlen);
/* idx_put, running overlap(arg) on the calling thread while the commit is in progress (the
 * caller's own fsync); returns when both are done, overlap's result in *overlap_rc. */
int idx_put_overlap(struct idx *ix, const struct idx_instance *in, enum idx_put_mode mode, int (*overlap)(void *),
                    void *arg, int *overlap_rc, char *err, size_t errlen);
/* Deletes an instance's row and decrements its series' count (start-up recovery). */
int idx_remove(struct idx *ix, const char *sop_uid);
/* Looks up a SOP Instance UID: 0 and *out filled, or TP_ENOENT. */
int idx_find(struct idx *ix, const char *sop_uid, struct idx_found *out);
int idx_counts(struct idx *ix, struct idx_counts *out);
/* Marks stable every receiving series whose last instance is at least stable_age_s old
 * (stable_at = now). *out (freed by the caller with free()) lists them; *n may be 0. */
int idx_sweep(struct idx *ix, double now, double stable_age_s, struct idx_stable **out, size_t *n);
/* The latest received_at in the index; TP_ENOENT if it holds no instance. */
int idx_newest(struct idx *ix, double *received_at);
/* Calls cb for the (at most limit) most recent instances received at or after since (start-up
 * recovery), newest first; a non-zero return from cb stops the walk and is returned. The
 * callback may call idx_set_file. */
int idx_each_since(struct idx *ix, double since, long limit, idx_row_cb cb, void *arg);
/* Sets the size and hash of an indexed instance to those of its file (durable on return). */
int idx_set_file(struct idx *ix, const char *sop_uid, int64_t size, const char *hash);
/* The schema version the index had when it was opened (0: created now). Start-up recovery uses
 * it: rows of a crash under a version before 3 follow that version's order (see recover.h). */
int idx_schema_from(struct idx *ix);
/* 0 while the index takes writes; else the error that stopped it (a failed flush: TP_EIO), with
 * what an operator must know in msg (health reports it). A backend without the op: always 0. */
int idx_status(struct idx *ix, char *msg, size_t msglen);
/* The series row of a Series Instance UID: 0 and *out, or TP_ENOENT. */
int idx_series_get(struct idx *ix, const char *series_uid, struct idx_series *out);
/* Calls cb with the path (relative to the data directory) of every instance of a series, in
 * no particular order; a non-zero return of cb stops the walk and is returned. */
int idx_series_files(struct idx *ix, const char *series_uid, int (*cb)(void *arg, const char *path), void *arg);
/* The read-only queries below run on reader connections of their own (a backend may keep one
 * per thread or a small pool): they never wait for a write and never block each other. A
 * callback must not call back into the index. A backend without them answers TP_ENOTSUP. */
/* The studies matching q, newest StudyDate first (then newest indexed first), at most q->limit
 * from q->offset; *total (may be NULL) is the number of all matches. */
int idx_query_studies(struct idx *ix, const struct idx_study_query *q, idx_study_cb cb, void *arg, int64_t *total);
/* One study: 0 and *out, or TP_ENOENT. */
int idx_study_get(struct idx *ix, const char *study_uid, struct idx_study *out);
/* The series of a study by SeriesNumber (absent last), then Series Instance UID; TP_ENOENT if
 * the study is unknown. */
int idx_study_series(struct idx *ix, const char *study_uid, idx_series_cb cb, void *arg);
/* The instances of a series by InstanceNumber (absent last), then SOP Instance UID, at most limit
 * (< 0: all) from offset; *total (may be NULL) their number. TP_ENOENT if the series is unknown. */
int idx_series_instances(struct idx *ix, const char *series_uid, long limit, long offset, idx_inst_cb cb, void *arg,
                         int64_t *total);
/* One instance by SOP Instance UID: 0 and *out, or TP_ENOENT. */
int idx_instance_get(struct idx *ix, const char *sop_uid, struct idx_inst *out);
/* A number that changes after every write committed through this index (never before the
 * write is visible to the queries): answers computed under an equal number are still true, so
 * they may be reused (the study list's cache). TP_ENOTSUP if the backend has none. */
int idx_generation(struct idx *ix, uint64_t *out);
/* Finishes pending writes and closes. NULL is a no-op. */
void idx_close(struct idx *ix);

#endif
