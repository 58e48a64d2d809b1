/* wevent: the worker's progress and result lines, the contract between `tetrapacs-worker run`
 * (which writes them on stdout) and tetrapacsd's worker pool (which parses them). Schema:
 * proto/worker-events.schema.json. One JSON object per line, each with "event" and "job":
 *
 *   {"event":"start","job":17,"pid":1234,"version":"0.4.0"}
 *   {"event":"stage","job":17,"stage":"segment"}                      a stage started
 *   {"event":"progress","job":17,"stage":"segment","fraction":0.42}   of the whole job, 0..1
 *   {"event":"stage_done","job":17,"stage":"segment","seconds":3.2,"figures":{...}}
 *   {"event":"warning","job":17,"stage":"tetrahedra","message":"..."} a degraded result
 *   {"event":"result","job":17,"seconds":12.3,"degraded":false,
 *    "files":[{"kind":"mask","name":"mask.nii.gz","size":123,"hash":"<32 hex>"}, ...]}
 *   {"event":"error","job":17,"stage":"segment","code":"TP_ESEED","exit":81,"message":"..."}
 *
 * Stages, in order: "volume", "segment", "surface", "remesh", "tetrahedra", "check", "write".
 * "job" is the spec's job_id (>= 1); 0 only on the error line of a spec too broken to give one.
 * A run ends with exactly one result or error line, then exits with 0 or the error's exit
 * status (proto/errors.def). File names are plain names inside the job's output_dir; hash is
 * XXH3-128 of the file's bytes, 32 lower-case hex digits (the same hash the store uses). */
#ifndef WEVENT_H
#define WEVENT_H

#include <stdint.h>
#include <stdio.h>

#ifdef __cplusplus
extern "C" {
#endif

struct cJSON;

enum wevent_kind { WEV_START, WEV_STAGE, WEV_PROGRESS, WEV_STAGE_DONE, WEV_WARNING, WEV_RESULT, WEV_ERROR };

#define WEVENT_MAX_FILES 4
#define WEVENT_LINE_MAX 65536   /* a longer line is a protocol error */

struct wevent_file {
  char kind[16];    /* "mask" | "mesh" | "report" | "volume" */
  char name[64];    /* plain file name inside output_dir */
  int64_t size;     /* bytes */
  char hash[33];    /* XXH3-128, hex */
};

struct wevent {
  enum wevent_kind kind;
  int64_t job_id;
  char stage[32];          /* STAGE, PROGRESS, STAGE_DONE, WARNING, ERROR ("" if none) */
  double fraction;         /* PROGRESS */
  double seconds;          /* STAGE_DONE: the stage's; RESULT: the whole run's */
  int degraded;            /* RESULT: a stage fell back (e.g. the mesh without its quality stage) */
  char code[32];           /* ERROR: "TP_E..." */
  int exit_status;         /* ERROR: the process exit status that follows */
  char message[512];       /* WARNING, ERROR */
  long pid;                /* START */
  char version[32];        /* START */
  int nfiles;              /* RESULT */
  struct wevent_file files[WEVENT_MAX_FILES];
};

/* Parses one line (without its newline; need not be NUL-terminated). Returns 0, or TP_EINVAL
 * with err saying what is wrong (not JSON, unknown event, missing or bad field): the server
 * treats that as a protocol error. "figures" of stage_done is not kept here (report.json has it). */
int wevent_parse(const char *line, size_t len, struct wevent *out, char *err, size_t errlen);
/* Writes ev as one line to f and flushes; figures (borrowed, may be NULL) is added to a
 * STAGE_DONE line. Returns 0 or TP_EIO / TP_ENOMEM. */
int wevent_write(FILE *f, const struct wevent *ev, const struct cJSON *figures);
/* The event's name ("start", "stage", ...). */
const char *wevent_kind_name(enum wevent_kind k);

#ifdef __cplusplus
}
#endif

#endif
