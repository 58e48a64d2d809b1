/* cfg: tetrapacsd's configuration. One JSON file (deploy/tetrapacs.json by default, relative
 * to the working directory; built-in defaults if that default file is absent) overridden by
 * command-line flags; every key has a flag. Unknown keys, wrong types and out-of-range values
 * are errors with a message naming the key. Plain data: no allocation, no I/O beyond reading
 * the file. */
#ifndef CFG_H
#define CFG_H

#include <stddef.h>

#include "log.h"

#define CFG_DEFAULT_FILE "deploy/tetrapacs.json"
#define CFG_AET_MAX 16       /* DICOM AE titles: 1..16 characters */
#define CFG_MAX_CALLERS 64   /* entries of allowed_callers */
#define CFG_MIN_PDU 131072   /* the contract: at least 128 KiB */

enum cfg_dup { CFG_DUP_KEEP = 0, CFG_DUP_REPLACE = 1 };
/* How an instance is made durable before Success (see store.c): fsync of the file and of its
 * directory ("file"), or one syncfs of the data file system ("filesystem"). */
enum cfg_sync { CFG_SYNC_FILE = 0, CFG_SYNC_FS = 1 };

struct cfg_caller {
  char aet[CFG_AET_MAX + 1];  /* calling AE title or "*" */
  char host[256];             /* peer address (numeric) or "*" */
};

struct cfg {
  char aet[CFG_AET_MAX + 1];  /* our AE title ("TETRAPACS") */
  char bind[64];              /* numeric IPv4 address to listen on ("0.0.0.0") */
  int dicom_port;             /* 11112 */
  int http_port;              /* 8080 */
  char data_dir[4096];        /* "./var" */
  enum log_level log_level;   /* info */
  int max_associations;       /* 16 concurrent associations */
  long max_pdu;               /* 262144: max PDU we offer to receive */
  int association_timeout_s;  /* 60: idle association is aborted after this */
  int shutdown_grace_s;       /* 30: SIGTERM waits this long for associations in flight */
  int stable_age_s;           /* 60: series without a new instance this long becomes stable */
  long min_free_mb;           /* 500: refuse (0xA700) below this much free space */
  enum cfg_dup duplicates;    /* keep (first wins) or replace */
  enum cfg_sync sync;         /* file (default) or filesystem */
  size_t n_allowed;           /* 0 = everyone may call */
  struct cfg_caller allowed[CFG_MAX_CALLERS];
};

/* Built-in defaults (the values of deploy/tetrapacs.json). */
void cfg_defaults(struct cfg *c);
/* Overlays the keys present in a JSON file onto c. TP_ENOENT if the file is missing,
 * TP_ECONFIG (detail in err) on a syntax error, unknown key, wrong type or bad value. */
int cfg_load_file(struct cfg *c, const char *path, char *err, size_t errlen);
/* Parses a JSON text (same rules as cfg_load_file; origin names it in messages). */
int cfg_load_text(struct cfg *c, const char *text, const char *origin, char *err, size_t errlen);
/* The whole start-up: defaults, then the config file (--config FILE, or CFG_DEFAULT_FILE if it
 * exists), then the flags. Returns 0, 1 if --help or --version was printed to stdout (caller
 * exits 0), or TP_ECONFIG / TP_EINVAL with detail in err. */
int cfg_from_args(struct cfg *c, int argc, char **argv, char *err, size_t errlen);
/* 1 if a caller (calling AE title, numeric peer address) may associate: the list is empty, or
 * one entry matches both (each side exact or "*"). */
int cfg_caller_allowed(const struct cfg *c, const char *aet, const char *host);
/* The usage text (static string). */
const char *cfg_usage(void);

#endif
