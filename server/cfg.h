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

/* Who may use the HTTP API: everyone, or the holders of a bearer token (server/auth.h). */
enum cfg_auth { CFG_AUTH_NONE = 0, CFG_AUTH_TOKEN = 1 };

#define CFG_MAX_AUTO 32      /* entries of auto_profiles (modality, profile) */
#define CFG_MAX_HOLIDAYS 64  /* dates of holidays (PEAK_HOLIDAYS_MAX) */

/* One automatic job: a stable series of this modality gets this profile computed. */
struct cfg_auto {
  char modality[17];          /* DICOM Modality (0008,0060), e.g. "CT" */
  char profile[32];           /* a job profile (proto/jobspec.h) */
};

#define CFG_CALLER_ADDRS 16  /* addresses kept for one allowed_callers host name */

/* One address range of an allow-list entry: IPv6, an IPv4 address held as IPv4-mapped
 * (::ffff:a.b.c.d, its prefix length + 96), so that one comparison serves both families. */
struct cfg_net {
  unsigned char addr[16];     /* network order, bits beyond the prefix zero */
  int bits;                   /* prefix length 0..128 */
};

struct cfg_caller {
  char aet[CFG_AET_MAX + 1];  /* calling AE title or "*" */
  char host[256];             /* as written: numeric IPv4 or IPv6 address, a range "addr/n", a host
                                 name (resolved once, at start-up), or "*" */
  int any_host;               /* host is "*" */
  int is_name;                /* host is a name; addrs holds what it resolved to */
  int n_addrs;                /* 1 for an address or range; 1..CFG_CALLER_ADDRS for a name */
  struct cfg_net addrs[CFG_CALLER_ADDRS];
};

struct cfg {
  char aet[CFG_AET_MAX + 1];  /* our AE title ("TETRAPACS") */
  char dicom_bind[64];        /* numeric IPv4 or IPv6 address the DICOM listener binds ("0.0.0.0";
                                 "::" = every IPv4 and IPv6 address) */
  char http_bind[64];         /* numeric IPv4 or IPv6 address the HTTP API binds ("127.0.0.1") */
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
  /* the worker pool (server/pool.h) */
  int workers;                /* 0: one slot per core */
  char worker_path[4096];     /* "": tetrapacs-worker beside tetrapacsd */
  int job_timeout_s;          /* 3600: a run still going after this is killed (retried) */
  long job_memory_mb;         /* 8192: address-space limit of a worker (0: none) */
  int job_max_attempts;       /* 3: runs before a retryable failure becomes final */
  int job_retry_s;            /* 10: back-off before the first retry, doubled for each next one */
  int job_threads;            /* 0: cores / workers (at least 1) */
  int job_nice;               /* 10: niceness of a worker (the listener keeps priority) */
  size_t n_auto;              /* auto_profiles: jobs queued when a series becomes stable */
  struct cfg_auto auto_profiles[CFG_MAX_AUTO];
  /* DICOM association slots (server/scp.cc) */
  int max_associations_per_peer;      /* 8: associations one peer address may hold at once */
  int association_request_timeout_s;  /* 5: a connection that sends no A-ASSOCIATE-RQ is dropped */
  /* DICOM TLS: a second listener on dicom_tls_port (0: none) with this certificate and key */
  int dicom_tls_port;
  char dicom_tls_cert[4096], dicom_tls_key[4096];
  char dicom_tls_ca[4096];            /* "": any client; else the client's certificate must chain to it */
  /* HTTP access control and transport (server/auth.h, server/http.c) */
  enum cfg_auth http_auth;            /* token (default): a bearer token on every route but health */
  enum cfg_auth metrics_auth;         /* none (default): /metrics open; token: a read token */
  char http_tls_cert[4096], http_tls_key[4096];  /* both set: HTTPS; both "": plain HTTP */
  int access_log_days;                /* 90: access-log rows older than this are pruned (0: kept) */
  /* the prefetch scheduler (server/sched.h, peak.h, clock.h; docs/scheduler.md) */
  int sched_policy;                   /* enum sched_policy: 0 peak-aware (default), 1 fifo, 2 priority */
  char timezone[64];                  /* IANA zone of the call-peak bins; "" = the system's */
  int n_holidays;
  int holidays[CFG_MAX_HOLIDAYS];     /* local dates YYYYMMDD counted as Sundays */
  double model_prior_weight;          /* 2: days of evidence the prior profile is worth */
  double model_half_life_days;        /* 28: decay of the observed calls */
  double model_daily_calls;           /* 400: the prior's weekday total of calls */
  double reserve_beta;                /* 1.5: r = ceil(a + beta sqrt(a)) */
  double hit_target;                  /* 0.95 (SCHED_HIT_TARGET): prefetch is behind while od_share > 1 - it; 0: never */
  char clock_start[64];               /* "": real time; else the virtual clock's start (ISO 8601 / Unix s) */
  double clock_speed;                 /* 1: virtual seconds per real second */
  char viewer_dir[4096];              /* the web viewer's files; "" = ../viewer beside tetrapacsd's bin/ */
  int http_timeout_s;                 /* 30: an HTTP connection with no bytes moving this long is closed */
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
/* 1 if a caller (calling AE title, numeric IPv4 or IPv6 peer address) may associate: the list is
 * empty, or one entry matches both (the AE title exact or "*"; the address inside one of the
 * entry's ranges, or "*"). An IPv4-mapped IPv6 peer (::ffff:a.b.c.d) is the IPv4 peer a.b.c.d. */
int cfg_caller_allowed(const struct cfg *c, const char *aet, const char *host);
/* Parses a numeric IPv4 or IPv6 address, or a range "addr/n", into n (IPv4 as IPv4-mapped).
 * 0, or -1 when s is neither. */
int cfg_parse_net(const char *s, struct cfg_net *n);
/* The number of worker slots (workers, or the cores when 0) and threads per job. */
int cfg_workers(const struct cfg *c);
int cfg_job_threads(const struct cfg *c);
/* A path key's value: value itself when set, else rel resolved against the directory of the
 * running tetrapacsd (/proc/self/exe), e.g. "tetrapacs-worker" or "../viewer". 0, TP_EPATH (does
 * not fit in n) or TP_EIO (the executable's path unreadable). */
int cfg_path_beside_self(const char *value, const char *rel, char *buf, size_t n);
/* The usage text (static string). */
const char *cfg_usage(void);

#endif
