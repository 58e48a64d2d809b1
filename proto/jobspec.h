/* jobspec: the job specification, the contract between tetrapacsd (which writes it) and
 * `tetrapacs-worker run JOB.json` (which reads it). Schema: proto/job.schema.json. One parser
 * and one validator serve both sides, so that what the server accepts from a client (POST
 * .../jobs "params") is exactly what the worker will run.
 *
 * A spec names the stored files of one series by their names inside series_dir (never a path
 * with '/': the worker reads series_dir/name and nothing else), the profile, the client's
 * parameters, the output directory, the stages and the limits the worker applies to itself
 * (address space, niceness, threads). Plain data; cJSON inside. */
#ifndef JOBSPEC_H
#define JOBSPEC_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

struct cJSON;

#define JOBSPEC_VERSION 1
#define JOBSPEC_PROFILE_MAX 32
#define JOBSPEC_UID_MAX 64

enum jobspec_stage { JOBSPEC_STAGE_MASK = 1, JOBSPEC_STAGE_MESH = 2 };

struct jobspec {
  int64_t job_id;                          /* >= 1 */
  char series_uid[JOBSPEC_UID_MAX + 1];    /* validated DICOM UID */
  char *series_dir;                        /* owned; absolute */
  char **files;                            /* owned; nfiles names inside series_dir, no '/' */
  size_t nfiles;                           /* >= 1 */
  char profile[JOBSPEC_PROFILE_MAX];       /* one of jobspec_profiles() */
  struct cJSON *params;                    /* owned; an object, validated (may be empty) */
  char *output_dir;                        /* owned; absolute */
  int stages;                              /* JOBSPEC_STAGE_* bits, non-zero; mesh needs mask */
  int threads;                             /* 1..256 */
  long memory_mb;                          /* address-space limit, 0 = none */
  int nice;                                /* 0..19 */
  int timeout_s;                           /* the server enforces it; informational here */
  long parent_pid;                         /* optional ("parent_pid"), 0 = not given: the pid of
                                              the server that started the worker; `run` refuses
                                              to start under any other parent */
};

/* The profiles a job may name (NULL-terminated static list): "ct-bone", "ct-organ",
 * "mr-brain", "generic". */
const char *const *jobspec_profiles(void);
/* 1 if name is a known profile. */
int jobspec_profile_known(const char *name);
/* Validates a client's params object for a profile (NULL = {}): known keys only, the right
 * types, values in range; ct-organ requires seed_mm. Returns 0 or TP_EJOB with err naming the
 * field ("params.seed_mm: ..."); TP_EPROFILE for an unknown profile. */
int jobspec_check_params(const char *profile, const struct cJSON *params, char *err, size_t errlen);
/* Canonical text of a params object (keys sorted, no spaces; "{}" for NULL), the key of
 * "one active job per (series, profile, params)". malloc'ed, freed by the caller; NULL on OOM. */
char *jobspec_params_canon(const struct cJSON *params);

/* Parses and validates a whole spec. On success *out is filled (free with jobspec_free). Returns
 * 0, or TP_EJOB with err naming the field, or TP_ENOMEM. */
int jobspec_parse(const char *text, struct jobspec *out, char *err, size_t errlen);
/* The spec as JSON text (malloc'ed, freed by the caller); NULL on OOM. */
char *jobspec_write(const struct jobspec *js);
/* Frees what a spec owns and zeroes it; NULL or a zeroed spec is a no-op. */
void jobspec_free(struct jobspec *js);

#ifdef __cplusplus
}
#endif

#endif
