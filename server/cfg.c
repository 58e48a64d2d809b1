/* cfg: defaults, JSON file and flags (see cfg.h). One table drives both the JSON keys and
 * the flags, so that every key has a flag and they cannot drift apart. */
#include "cfg.h"

#include "clock.h"
#include "jobspec.h"
#include "sched.h"
#include "tp_err.h"
#include "version.h"

#include <arpa/inet.h>
#include <cjson/cJSON.h>
#include <errno.h>
#include <limits.h>
#include <netdb.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

enum kind { K_STR, K_INT, K_LEVEL, K_DUP, K_SYNC, K_CALLERS, K_AUTO, K_AUTH,
            K_DBL,        /* a number; lo and hi are its range in thousandths (lo 1: > 0) */
            K_POLICY,     /* the scheduler's policy name (server/sched.h) */
            K_HOLIDAYS }; /* an array of "YYYY-MM-DD" (flag: a comma-separated list) */

struct key {
  const char *json;  /* key in the file */
  const char *flag;  /* --flag */
  enum kind kind;
  size_t off;        /* offset in struct cfg */
  size_t size;       /* buffer size for strings */
  long lo, hi;       /* range for numbers */
};

#define OFF(f) offsetof(struct cfg, f)
static const struct key keys[] = {
  {"aet", "--aet", K_STR, OFF(aet), CFG_AET_MAX + 1, 0, 0},
  {"dicom_bind", "--dicom-bind", K_STR, OFF(dicom_bind), 64, 0, 0},
  {"dicom_port", "--dicom-port", K_INT, OFF(dicom_port), sizeof(int), 1, 65535},
  {"http_port", "--http-port", K_INT, OFF(http_port), sizeof(int), 1, 65535},
  {"data_dir", "--data-dir", K_STR, OFF(data_dir), 4096, 0, 0},
  {"log_level", "--log-level", K_LEVEL, OFF(log_level), 0, 0, 0},
  {"max_associations", "--max-associations", K_INT, OFF(max_associations), sizeof(int), 1, 1024},
  {"max_pdu", "--max-pdu", K_INT, OFF(max_pdu), sizeof(long), CFG_MIN_PDU, 16777216},
  {"association_timeout_s", "--association-timeout-s", K_INT, OFF(association_timeout_s), sizeof(int), 1, 86400},
  {"shutdown_grace_s", "--shutdown-grace-s", K_INT, OFF(shutdown_grace_s), sizeof(int), 0, 3600},
  {"stable_age_s", "--stable-age-s", K_INT, OFF(stable_age_s), sizeof(int), 1, 31536000},
  {"min_free_mb", "--min-free-mb", K_INT, OFF(min_free_mb), sizeof(long), 0, LONG_MAX / 2},
  {"duplicates", "--duplicates", K_DUP, OFF(duplicates), 0, 0, 0},
  {"sync", "--sync", K_SYNC, OFF(sync), 0, 0, 0},
  {"allowed_callers", "--allow", K_CALLERS, 0, 0, 0, 0},
  {"http_bind", "--http-bind", K_STR, OFF(http_bind), 64, 0, 0},
  {"workers", "--workers", K_INT, OFF(workers), sizeof(int), 0, 64},
  {"worker_path", "--worker-path", K_STR, OFF(worker_path), 4096, 0, 0},
  {"job_timeout_s", "--job-timeout-s", K_INT, OFF(job_timeout_s), sizeof(int), 1, 604800},
  {"job_memory_mb", "--job-memory-mb", K_INT, OFF(job_memory_mb), sizeof(long), 0, 1048576},
  {"job_max_attempts", "--job-max-attempts", K_INT, OFF(job_max_attempts), sizeof(int), 1, 100},
  {"job_retry_s", "--job-retry-s", K_INT, OFF(job_retry_s), sizeof(int), 0, 86400},
  {"job_threads", "--job-threads", K_INT, OFF(job_threads), sizeof(int), 0, 256},
  {"job_nice", "--job-nice", K_INT, OFF(job_nice), sizeof(int), 0, 19},
  {"auto_profiles", "--auto-profile", K_AUTO, 0, 0, 0, 0},
  {"max_associations_per_peer", "--max-associations-per-peer", K_INT, OFF(max_associations_per_peer), sizeof(int), 1, 1024},
  {"association_request_timeout_s", "--association-request-timeout-s", K_INT, OFF(association_request_timeout_s),
   sizeof(int), 1, 3600},
  {"dicom_tls_port", "--dicom-tls-port", K_INT, OFF(dicom_tls_port), sizeof(int), 0, 65535},
  {"dicom_tls_cert", "--dicom-tls-cert", K_STR, OFF(dicom_tls_cert), 4096, 0, 0},
  {"dicom_tls_key", "--dicom-tls-key", K_STR, OFF(dicom_tls_key), 4096, 0, 0},
  {"dicom_tls_ca", "--dicom-tls-ca", K_STR, OFF(dicom_tls_ca), 4096, 0, 0},
  {"http_auth", "--http-auth", K_AUTH, OFF(http_auth), 0, 0, 0},
  {"metrics_auth", "--metrics-auth", K_AUTH, OFF(metrics_auth), 0, 0, 0},
  {"http_tls_cert", "--http-tls-cert", K_STR, OFF(http_tls_cert), 4096, 0, 0},
  {"http_tls_key", "--http-tls-key", K_STR, OFF(http_tls_key), 4096, 0, 0},
  {"access_log_days", "--access-log-days", K_INT, OFF(access_log_days), sizeof(int), 0, 36500},
  /* the prefetch scheduler (docs/scheduler.md) */
  {"policy", "--policy", K_POLICY, OFF(sched_policy), 0, 0, 0},
  {"timezone", "--timezone", K_STR, OFF(timezone), 64, 0, 0},
  {"holidays", "--holidays", K_HOLIDAYS, 0, 0, 0, 0},
  {"model_prior_weight", "--model-prior-weight", K_DBL, OFF(model_prior_weight), 0, 1, 1000000},
  {"model_half_life_days", "--model-half-life-days", K_DBL, OFF(model_half_life_days), 0, 1, 3650000},
  {"model_daily_calls", "--model-daily-calls", K_DBL, OFF(model_daily_calls), 0, 0, 1000000000},
  {"reserve_beta", "--reserve-beta", K_DBL, OFF(reserve_beta), 0, 0, 10000},
  {"hit_target", "--hit-target", K_DBL, OFF(hit_target), 0, 0, 999},
  {"clock_start", "--clock-start", K_STR, OFF(clock_start), 64, 0, 0},
  {"clock_speed", "--clock-speed", K_DBL, OFF(clock_speed), 0, 1, 10000000},
  /* the web viewer's files (docs/viewer.md) */
  {"viewer_dir", "--viewer-dir", K_STR, OFF(viewer_dir), 4096, 0, 0},
  /* the HTTP API's inactivity timeout (server/http.c, docs/api.md "Errors") */
  {"http_timeout_s", "--http-timeout-s", K_INT, OFF(http_timeout_s), sizeof(int), 1, 3600},
};
#define NKEYS (sizeof keys / sizeof keys[0])

/* Keys and flags that were renamed: refused with the new name (one source of truth per setting). */
static const struct { const char *json, *flag, *now; } renamed[] = {
  {"bind", "--bind", "dicom_bind (--dicom-bind); the HTTP API has its own http_bind"},
};
#define NRENAMED (sizeof renamed / sizeof renamed[0])

const char *cfg_usage(void)
{
  return "usage: tetrapacsd [--config FILE] [--data-dir DIR] [--dicom-port N] [--http-port N]\n"
         "                  [--aet TITLE] [--dicom-bind ADDR] [--log-level debug|info|warn|error]\n"
         "                  [--max-associations N] [--max-pdu BYTES] [--stable-age-s N]\n"
         "                  [--min-free-mb N] [--duplicates keep|replace] [--sync file|filesystem]\n"
         "                  [--association-timeout-s N] [--shutdown-grace-s N]\n"
         "                  [--allow AET@HOST]... (AET or HOST may be *)\n"
         "                  [--http-bind ADDR] [--workers N] [--worker-path FILE]\n"
         "                  [--job-timeout-s N] [--job-memory-mb N] [--job-max-attempts N]\n"
         "                  [--job-retry-s N] [--job-threads N] [--job-nice N]\n"
         "                  [--auto-profile MODALITY=PROFILE | none]...\n"
         "                  [--max-associations-per-peer N] [--association-request-timeout-s N]\n"
         "                  [--dicom-tls-port N] [--dicom-tls-cert FILE] [--dicom-tls-key FILE]\n"
         "                  [--dicom-tls-ca FILE] [--http-auth token|none] [--metrics-auth token|none]\n"
         "                  [--http-tls-cert FILE] [--http-tls-key FILE] [--access-log-days N]\n"
         "                  [--policy peak-aware|fifo|priority] [--timezone ZONE] [--holidays D,D...]\n"
         "                  [--model-prior-weight X] [--model-half-life-days X] [--model-daily-calls X]\n"
         "                  [--reserve-beta X] [--hit-target F] [--clock-start ISO8601|UNIX_S]\n"
         "                  [--clock-speed K] [--viewer-dir DIR] [--http-timeout-s N]\n"
         "Flags override the JSON config (default " CFG_DEFAULT_FILE " if it exists).\n";
}

static int fail(char *err, size_t errlen, const char *fmt, const char *a, const char *b)
{
  if (err && errlen) snprintf(err, errlen, fmt, a, b);
  return TP_ECONFIG;
}

void cfg_defaults(struct cfg *c)
{
  memset(c, 0, sizeof *c);
  strcpy(c->aet, "TETRAPACS");
  strcpy(c->dicom_bind, "0.0.0.0");
  c->dicom_port = 11112;
  c->http_port = 8080;
  strcpy(c->data_dir, "./var");
  c->log_level = LOGL_INFO;
  c->max_associations = 16;
  c->max_pdu = 262144;
  c->association_timeout_s = 60;
  c->shutdown_grace_s = 30;
  c->stable_age_s = 60;
  c->min_free_mb = 500;
  c->duplicates = CFG_DUP_KEEP;
  c->sync = CFG_SYNC_FILE;
  c->n_allowed = 0;
  strcpy(c->http_bind, "127.0.0.1");
  c->workers = 0;
  c->job_timeout_s = 3600;
  c->job_memory_mb = 8192;
  c->job_max_attempts = 3;
  c->job_retry_s = 10;
  c->job_threads = 0;
  c->job_nice = 10;
  c->n_auto = 2;
  strcpy(c->auto_profiles[0].modality, "CT");
  strcpy(c->auto_profiles[0].profile, "ct-bone");
  strcpy(c->auto_profiles[1].modality, "MR");
  strcpy(c->auto_profiles[1].profile, "mr-brain");
  c->max_associations_per_peer = 8;
  c->association_request_timeout_s = 5;
  c->dicom_tls_port = 0;
  c->http_auth = CFG_AUTH_TOKEN;
  c->metrics_auth = CFG_AUTH_NONE;
  c->access_log_days = 90;
  c->sched_policy = 0;   /* peak-aware */
  c->model_prior_weight = 2;
  c->model_half_life_days = 28;
  c->model_daily_calls = 400;
  c->reserve_beta = 1.5;
  c->hit_target = SCHED_HIT_TARGET;
  c->clock_speed = 1;
  c->http_timeout_s = 30;
}

static int cores(void)
{
  long n = sysconf(_SC_NPROCESSORS_ONLN);
  return n < 1 ? 1 : n > 64 ? 64 : (int)n;
}

int cfg_path_beside_self(const char *value, const char *rel, char *buf, size_t n)
{
  if (value[0]) return snprintf(buf, n, "%s", value) >= (int)n ? TP_EPATH : 0;
  char self[PATH_MAX];
  ssize_t k = readlink("/proc/self/exe", self, sizeof self - 1);
  if (k <= 0) return TP_EIO;
  self[k] = 0;
  char *slash = strrchr(self, '/');
  if (!slash) return TP_EPATH;
  *slash = 0;
  return snprintf(buf, n, "%s/%s", self, rel) >= (int)n ? TP_EPATH : 0;
}

int cfg_workers(const struct cfg *c) { return c->workers > 0 ? c->workers : cores(); }

int cfg_job_threads(const struct cfg *c)
{
  if (c->job_threads > 0) return c->job_threads;
  int n = cores() / cfg_workers(c);
  return n < 1 ? 1 : n;
}

/* A profile name: what jobspec_profile_known accepts. */
static int add_auto(struct cfg *c, const char *modality, const char *profile, char *err, size_t errlen)
{
  if (!*modality || strlen(modality) >= sizeof c->auto_profiles[0].modality)
    return fail(err, errlen, "auto_profiles: bad modality \"%s\"%s", modality, "");
  for (const char *p = modality; *p; p++)
    if (!((*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9') || *p == '_'))
      return fail(err, errlen, "auto_profiles: bad modality \"%s\" (upper-case DICOM Modality)%s", modality, "");
  if (!jobspec_profile_known(profile))
    return fail(err, errlen, "auto_profiles: unknown profile \"%s\" for %s", profile, modality);
  if (c->n_auto >= CFG_MAX_AUTO) return fail(err, errlen, "auto_profiles: more than %s entries%s", "32", "");
  for (size_t i = 0; i < c->n_auto; i++)
    if (!strcmp(c->auto_profiles[i].modality, modality) && !strcmp(c->auto_profiles[i].profile, profile)) return 0;
  struct cfg_auto *e = &c->auto_profiles[c->n_auto++];
  strcpy(e->modality, modality);
  snprintf(e->profile, sizeof e->profile, "%s", profile);
  return 0;
}


/* AE title: 1..16 printable characters, no backslash, not only spaces. */
static int aet_ok(const char *s, int allow_star)
{
  size_t n = strlen(s);
  if (n == 0 || n > CFG_AET_MAX) return 0;
  if (allow_star && strcmp(s, "*") == 0) return 1;
  int nonspace = 0;
  for (size_t i = 0; i < n; i++) {
    unsigned char ch = (unsigned char)s[i];
    if (ch < 0x20 || ch > 0x7e || ch == '\\') return 0;
    if (ch != ' ') nonspace = 1;
  }
  return nonspace;
}

static int set_str(struct cfg *c, const struct key *k, const char *v, char *err, size_t errlen)
{
  if (strlen(v) >= k->size) return fail(err, errlen, "%s: value too long: \"%s\"", k->json, v);
  if (k->off == OFF(aet) && !aet_ok(v, 0))
    return fail(err, errlen, "%s: not a valid AE title (1-16 printable characters): \"%s\"", k->json, v);
  if (k->off == OFF(dicom_bind) || k->off == OFF(http_bind)) {
    unsigned char a[sizeof(struct in6_addr)];
    if (inet_pton(AF_INET, v, a) != 1 && inet_pton(AF_INET6, v, a) != 1)
      return fail(err, errlen, "%s: not a numeric IPv4 or IPv6 address (a host name is not resolved): \"%s\"",
                  k->json, v);
  }
  if (k->off == OFF(data_dir) && !*v) return fail(err, errlen, "%s: empty%s", k->json, "");
  strcpy((char *)c + k->off, v);
  return 0;
}

static int set_int(struct cfg *c, const struct key *k, long v, char *err, size_t errlen)
{
  if (v < k->lo || v > k->hi) {
    char a[32], b[64];
    snprintf(a, sizeof a, "%ld", v);
    snprintf(b, sizeof b, "%ld..%ld", k->lo, k->hi);
    if (err && errlen) snprintf(err, errlen, "%s: %s is out of range %s", k->json, a, b);
    return TP_ECONFIG;
  }
  if (k->size == sizeof(int)) *(int *)((char *)c + k->off) = (int)v;
  else *(long *)((char *)c + k->off) = v;
  return 0;
}

static int set_level(struct cfg *c, const char *v, char *err, size_t errlen)
{
  if (log_parse_level(v, &c->log_level) != 0)
    return fail(err, errlen, "log_level: \"%s\" is not one of debug, info, warn, error%s", v, "");
  return 0;
}

static int set_dup(struct cfg *c, const char *v, char *err, size_t errlen)
{
  if (strcmp(v, "keep") == 0) c->duplicates = CFG_DUP_KEEP;
  else if (strcmp(v, "replace") == 0) c->duplicates = CFG_DUP_REPLACE;
  else return fail(err, errlen, "duplicates: \"%s\" is not keep or replace%s", v, "");
  return 0;
}

static int set_auth(struct cfg *c, const struct key *k, const char *v, char *err, size_t errlen)
{
  enum cfg_auth *a = (enum cfg_auth *)((char *)c + k->off);
  if (strcmp(v, "token") == 0) *a = CFG_AUTH_TOKEN;
  else if (strcmp(v, "none") == 0) *a = CFG_AUTH_NONE;
  else return fail(err, errlen, "%s: \"%s\" is not token or none", k->json, v);
  return 0;
}

static int set_sync(struct cfg *c, const char *v, char *err, size_t errlen)
{
  if (strcmp(v, "file") == 0) c->sync = CFG_SYNC_FILE;
  else if (strcmp(v, "filesystem") == 0) c->sync = CFG_SYNC_FS;
  else return fail(err, errlen, "sync: \"%s\" is not file or filesystem%s", v, "");
  return 0;
}

/* "addr" or "addr/n", IPv4 or IPv6 -> n (IPv4 as IPv4-mapped IPv6, prefix + 96); 0 or -1. */
int cfg_parse_net(const char *s, struct cfg_net *n)
{
  char ip[INET6_ADDRSTRLEN];
  const char *slash = strchr(s, '/');
  size_t len = slash ? (size_t)(slash - s) : strlen(s);
  if (len == 0 || len >= sizeof ip) return -1;
  memcpy(ip, s, len);
  ip[len] = 0;
  struct in_addr v4;
  int is4 = inet_pton(AF_INET, ip, &v4) == 1;
  memset(n, 0, sizeof *n);
  if (is4) {
    n->addr[10] = n->addr[11] = 0xff;
    memcpy(n->addr + 12, &v4, 4);
  } else if (inet_pton(AF_INET6, ip, n->addr) != 1) {
    return -1;
  }
  long bits = is4 ? 32 : 128;
  if (slash) {
    char *end;
    errno = 0;
    bits = strtol(slash + 1, &end, 10);
    if (end == slash + 1 || *end || errno || bits < 0 || bits > (is4 ? 32 : 128)) return -1;
  }
  /* an IPv4-mapped IPv6 address is the IPv4 address (its range too, when it stays inside ::ffff:0:0/96) */
  n->bits = (int)(is4 ? bits + 96 : bits);
  for (int i = 0; i < 16; i++) {
    int keep = n->bits - 8 * i;
    if (keep <= 0) n->addr[i] = 0;
    else if (keep < 8) n->addr[i] &= (unsigned char)(0xff << (8 - keep));
  }
  return 0;
}

static int net_contains(const struct cfg_net *net, const unsigned char a[16])
{
  int full = net->bits / 8, rest = net->bits % 8;
  if (memcmp(net->addr, a, (size_t)full) != 0) return 0;
  return rest == 0 || (net->addr[full] == (a[full] & (unsigned char)(0xff << (8 - rest))));
}

/* A host name: every address it resolves to now (getaddrinfo, both families), each a /128. */
static int resolve_host(struct cfg_caller *e, char *err, size_t errlen)
{
  struct addrinfo hints, *res = NULL;
  memset(&hints, 0, sizeof hints);
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  int g = getaddrinfo(e->host, NULL, &hints, &res);
  if (g != 0)
    return fail(err, errlen, "allowed_callers: host \"%s\" does not resolve (%s); use its address or fix the name",
                e->host, g == EAI_SYSTEM ? strerror(errno) : gai_strerror(g));
  e->n_addrs = 0;
  for (struct addrinfo *ai = res; ai; ai = ai->ai_next) {
    struct cfg_net n;
    memset(&n, 0, sizeof n);
    n.bits = 128;
    if (ai->ai_family == AF_INET) {
      n.addr[10] = n.addr[11] = 0xff;
      memcpy(n.addr + 12, &((struct sockaddr_in *)ai->ai_addr)->sin_addr, 4);
    } else if (ai->ai_family == AF_INET6) {
      memcpy(n.addr, &((struct sockaddr_in6 *)ai->ai_addr)->sin6_addr, 16);
    } else {
      continue;
    }
    int dup = 0;
    for (int i = 0; i < e->n_addrs; i++) dup |= memcmp(e->addrs[i].addr, n.addr, 16) == 0;
    if (!dup && e->n_addrs < CFG_CALLER_ADDRS) e->addrs[e->n_addrs++] = n;
  }
  freeaddrinfo(res);
  if (e->n_addrs == 0)
    return fail(err, errlen, "allowed_callers: host \"%s\" resolves to no IPv4 or IPv6 address%s", e->host, "");
  return 0;
}

static int add_caller(struct cfg *c, const char *aet, const char *host, char *err, size_t errlen)
{
  if (c->n_allowed >= CFG_MAX_CALLERS)
    return fail(err, errlen, "allowed_callers: more than %s entries%s", "64", "");
  if (!aet_ok(aet, 1)) return fail(err, errlen, "allowed_callers: bad AE title \"%s\"%s", aet, "");
  if (!*host || strlen(host) >= sizeof c->allowed[0].host)
    return fail(err, errlen, "allowed_callers: bad host \"%s\"%s", host, "");
  struct cfg_caller e;
  memset(&e, 0, sizeof e);
  strcpy(e.aet, aet);
  strcpy(e.host, host);
  if (strcmp(host, "*") == 0) {
    e.any_host = 1;
  } else if (cfg_parse_net(host, &e.addrs[0]) == 0) {
    e.n_addrs = 1;
  } else if (strchr(host, '/') || strchr(host, ':')) {
    return fail(err, errlen, "allowed_callers: host \"%s\" is not a valid address or range (a.b.c.d/n, "
                "IPv6/n)%s", host, "");
  } else {
    /* a name is resolved once, here: the listener matches numeric peer addresses only (no
     * reverse lookup per association, which a slow resolver would stall) */
    int rc = resolve_host(&e, err, errlen);
    if (rc) return rc;
    e.is_name = 1;
  }
  c->allowed[c->n_allowed++] = e;
  return 0;
}

static int set_dbl(struct cfg *c, const struct key *k, double v, char *err, size_t errlen)
{
  double lo = k->lo / 1000.0, hi = k->hi / 1000.0;
  if (!(v >= lo && v <= hi) || (k->lo == 1 && !(v > 0))) {
    char a[32], b[64];
    snprintf(a, sizeof a, "%g", v);
    snprintf(b, sizeof b, k->lo == 1 ? "(0, %g]" : "%g..%g", k->lo == 1 ? hi : lo, hi);
    if (err && errlen) snprintf(err, errlen, "%s: %s is out of range %s", k->json, a, b);
    return TP_ECONFIG;
  }
  *(double *)((char *)c + k->off) = v;
  return 0;
}

static int set_policy(struct cfg *c, const char *v, char *err, size_t errlen)
{
  static const char *const names[] = {"peak-aware", "fifo", "priority"};  /* enum sched_policy */
  for (int i = 0; i < 3; i++)
    if (!strcmp(v, names[i])) { c->sched_policy = i; return 0; }
  return fail(err, errlen, "policy: \"%s\" is not peak-aware, fifo or priority%s", v, "");
}

/* "YYYY-MM-DD" -> YYYYMMDD appended to the holidays; TP_ECONFIG if malformed or too many. */
static int add_holiday(struct cfg *c, const char *v, char *err, size_t errlen)
{
  int y, m, d;
  char tail;
  if (strlen(v) != 10 || sscanf(v, "%4d-%2d-%2d%c", &y, &m, &d, &tail) != 3 || m < 1 || m > 12 || d < 1 || d > 31)
    return fail(err, errlen, "holidays: \"%s\" is not a date YYYY-MM-DD%s", v, "");
  if (c->n_holidays >= CFG_MAX_HOLIDAYS) return fail(err, errlen, "holidays: more than %s dates%s", "64", "");
  c->holidays[c->n_holidays++] = y * 10000 + m * 100 + d;
  return 0;
}

int cfg_load_text(struct cfg *c, const char *text, const char *origin, char *err, size_t errlen)
{
  int rc = TP_ECONFIG;
  cJSON *root = cJSON_Parse(text);
  if (!root || !cJSON_IsObject(root)) {
    fail(err, errlen, "%s: not a JSON object (syntax error near \"%.20s\")", origin,
         cJSON_GetErrorPtr() ? cJSON_GetErrorPtr() : "");
    goto fail;
  }
  for (cJSON *it = root->child; it; it = it->next) {
    const struct key *k = NULL;
    for (size_t i = 0; i < NKEYS; i++)
      if (it->string && strcmp(it->string, keys[i].json) == 0) k = &keys[i];
    for (size_t i = 0; !k && it->string && i < NRENAMED; i++)
      if (strcmp(it->string, renamed[i].json) == 0) {
        fail(err, errlen, "%s: key \"%s\" was renamed: use %s", origin, renamed[i].now);
        goto fail;
      }
    if (!k) { fail(err, errlen, "%s: unknown key \"%s\"", origin, it->string ? it->string : ""); goto fail; }
    switch (k->kind) {
    case K_STR: case K_LEVEL: case K_DUP: case K_SYNC: case K_AUTH: case K_POLICY:
      if (!cJSON_IsString(it)) { fail(err, errlen, "%s: key \"%s\" must be a string", origin, k->json); goto fail; }
      if (k->kind == K_POLICY && set_policy(c, it->valuestring, err, errlen)) goto fail;
      if (k->kind == K_AUTH && set_auth(c, k, it->valuestring, err, errlen)) goto fail;
      if (k->kind == K_STR && set_str(c, k, it->valuestring, err, errlen)) goto fail;
      if (k->kind == K_LEVEL && set_level(c, it->valuestring, err, errlen)) goto fail;
      if (k->kind == K_DUP && set_dup(c, it->valuestring, err, errlen)) goto fail;
      if (k->kind == K_SYNC && set_sync(c, it->valuestring, err, errlen)) goto fail;
      break;
    case K_INT: {
      if (!cJSON_IsNumber(it) || it->valuedouble != (double)(long)it->valuedouble) {
        fail(err, errlen, "%s: key \"%s\" must be an integer", origin, k->json);
        goto fail;
      }
      if (set_int(c, k, (long)it->valuedouble, err, errlen)) goto fail;
      break;
    }
    case K_DBL:
      if (!cJSON_IsNumber(it)) { fail(err, errlen, "%s: key \"%s\" must be a number", origin, k->json); goto fail; }
      if (set_dbl(c, k, it->valuedouble, err, errlen)) goto fail;
      break;
    case K_HOLIDAYS:
      if (!cJSON_IsArray(it)) { fail(err, errlen, "%s: key \"%s\" must be an array of \"YYYY-MM-DD\"", origin, k->json); goto fail; }
      c->n_holidays = 0;
      for (cJSON *e = it->child; e; e = e->next) {
        if (!cJSON_IsString(e)) { fail(err, errlen, "%s: key \"%s\": dates are strings", origin, k->json); goto fail; }
        if (add_holiday(c, e->valuestring, err, errlen)) goto fail;
      }
      break;
    case K_AUTO: {
      if (!cJSON_IsObject(it)) { fail(err, errlen, "%s: key \"%s\" must be an object {\"CT\": [\"ct-bone\"], ...}", origin, k->json); goto fail; }
      c->n_auto = 0;
      for (cJSON *m = it->child; m; m = m->next) {
        if (!cJSON_IsArray(m)) { fail(err, errlen, "%s: auto_profiles.%s must be an array of profiles", origin, m->string ? m->string : ""); goto fail; }
        for (cJSON *e = m->child; e; e = e->next) {
          if (!cJSON_IsString(e)) { fail(err, errlen, "%s: auto_profiles.%s: profiles are strings", origin, m->string ? m->string : ""); goto fail; }
          if (add_auto(c, m->string ? m->string : "", e->valuestring, err, errlen)) goto fail;
        }
      }
      break;
    }
    case K_CALLERS: {
      if (!cJSON_IsArray(it)) { fail(err, errlen, "%s: key \"%s\" must be an array", origin, k->json); goto fail; }
      c->n_allowed = 0;
      for (cJSON *e = it->child; e; e = e->next) {
        cJSON *aet = cJSON_GetObjectItemCaseSensitive(e, "aet");
        cJSON *host = cJSON_GetObjectItemCaseSensitive(e, "host");
        if (!cJSON_IsObject(e) || !cJSON_IsString(aet) || !cJSON_IsString(host) ||
            cJSON_GetArraySize(e) != 2) {
          fail(err, errlen, "%s: each allowed_callers entry must be {\"aet\": \"...\", \"host\": \"...\"}%s", origin, "");
          goto fail;
        }
        if (add_caller(c, aet->valuestring, host->valuestring, err, errlen)) goto fail;
      }
      break;
    }
    }
  }
  rc = 0;
fail:
  cJSON_Delete(root);
  return rc;
}

int cfg_load_file(struct cfg *c, const char *path, char *err, size_t errlen)
{
  FILE *f = fopen(path, "rb");
  if (!f) {
    if (err && errlen) snprintf(err, errlen, "%s: %s", path, strerror(errno));
    return errno == ENOENT ? TP_ENOENT : TP_ECONFIG;
  }
  char *buf = NULL;
  int rc = TP_ECONFIG;
  if (fseek(f, 0, SEEK_END) != 0) goto fail;
  long n = ftell(f);
  if (n < 0 || n > 1 << 20) { fail(err, errlen, "%s: unreadable or larger than 1 MiB%s", path, ""); goto fail; }
  rewind(f);
  buf = malloc((size_t)n + 1);
  if (!buf) { rc = TP_ENOMEM; goto fail; }
  if (fread(buf, 1, (size_t)n, f) != (size_t)n) { fail(err, errlen, "%s: read error%s", path, ""); goto fail; }
  buf[n] = 0;
  rc = cfg_load_text(c, buf, path, err, errlen);
fail:
  free(buf);
  fclose(f);
  return rc;
}

static int parse_long(const char *s, long *out)
{
  char *end;
  errno = 0;
  long v = strtol(s, &end, 10);
  if (errno || end == s || *end) return -1;
  *out = v;
  return 0;
}

int cfg_caller_allowed(const struct cfg *c, const char *aet, const char *host)
{
  if (c->n_allowed == 0) return 1;
  struct cfg_net peer;
  int have_peer = host && cfg_parse_net(host, &peer) == 0 && !strchr(host, '/');
  for (size_t i = 0; i < c->n_allowed; i++) {
    const struct cfg_caller *e = &c->allowed[i];
    if (!(strcmp(e->aet, "*") == 0 || (aet && strcmp(e->aet, aet) == 0))) continue;
    if (e->any_host) return 1;
    for (int j = 0; have_peer && j < e->n_addrs; j++)
      if (net_contains(&e->addrs[j], peer.addr)) return 1;
  }
  return 0;
}

/* What no single key can check: settings that only make sense together. */
static int cfg_check(const struct cfg *c, char *err, size_t errlen)
{
  if (!*c->http_tls_cert != !*c->http_tls_key)
    return fail(err, errlen, "http_tls_cert and http_tls_key: set both (HTTPS) or neither (plain HTTP)%s%s", "", "");
  if (c->dicom_tls_port && (!*c->dicom_tls_cert || !*c->dicom_tls_key))
    return fail(err, errlen, "dicom_tls_port: needs dicom_tls_cert and dicom_tls_key%s%s", "", "");
  if (c->dicom_tls_port && c->dicom_tls_port == c->dicom_port)
    return fail(err, errlen, "dicom_tls_port: must differ from dicom_port (%s)%s", "both the same", "");
  double t;
  if (clk_parse_start(c->clock_start, &t) != 0)
    return fail(err, errlen, "clock_start: \"%s\" is not Unix seconds or ISO 8601 with Z or an offset "
                "(2026-12-24T06:00:00+01:00)%s", c->clock_start, "");
  /* glibc takes an unknown zone for UTC without a word: the name must be a zone file */
  if (c->timezone[0]) {
    char zp[160];
    snprintf(zp, sizeof zp, "/usr/share/zoneinfo/%s", c->timezone);
    if (c->timezone[0] == '/' || strstr(c->timezone, "..") || access(zp, R_OK) != 0)
      return fail(err, errlen, "timezone: \"%s\" is not an IANA time zone of this system (%s)", c->timezone,
                  "/usr/share/zoneinfo");
  }
  return 0;
}

int cfg_from_args(struct cfg *c, int argc, char **argv, char *err, size_t errlen)
{
  const char *file = NULL;
  cfg_defaults(c);
  /* pass 1: --help, --version, --config */
  for (int i = 1; i < argc; i++) {
    if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0) { fputs(cfg_usage(), stdout); return 1; }
    if (strcmp(argv[i], "--version") == 0) { printf("tetrapacsd %s\n", TP_VERSION); return 1; }
    if (strcmp(argv[i], "--config") == 0) {
      if (i + 1 >= argc) return fail(err, errlen, "--config needs a value%s%s", "", "");
      file = argv[++i];
    } else if (strncmp(argv[i], "--config=", 9) == 0) {
      file = argv[i] + 9;
    }
  }
  if (file) {
    int rc = cfg_load_file(c, file, err, errlen);
    if (rc) return rc == TP_ENOENT ? TP_ECONFIG : rc;
  } else {
    int rc = cfg_load_file(c, CFG_DEFAULT_FILE, err, errlen);
    if (rc && rc != TP_ENOENT) return rc;
  }
  /* pass 2: flags override the file; --allow replaces the file's list */
  int allow_seen = 0, auto_seen = 0;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i], *v = NULL;
    char name[64];
    const char *eq = strchr(a, '=');
    if (strncmp(a, "--", 2) != 0) return fail(err, errlen, "unexpected argument \"%s\"%s", a, "");
    if (eq) {
      size_t n = (size_t)(eq - a);
      if (n >= sizeof name) return fail(err, errlen, "unknown flag \"%s\"%s", a, "");
      memcpy(name, a, n);
      name[n] = 0;
      v = eq + 1;
    } else {
      snprintf(name, sizeof name, "%s", a);
      if (i + 1 >= argc) return fail(err, errlen, "%s needs a value%s", name, "");
      v = argv[++i];
    }
    if (strcmp(name, "--config") == 0) continue;
    const struct key *k = NULL;
    for (size_t j = 0; j < NKEYS; j++)
      if (strcmp(name, keys[j].flag) == 0) k = &keys[j];
    for (size_t j = 0; !k && j < NRENAMED; j++)
      if (strcmp(name, renamed[j].flag) == 0) return fail(err, errlen, "%s was renamed: use %s", name, renamed[j].now);
    if (!k) return fail(err, errlen, "unknown flag \"%s\" (see --help)%s", name, "");
    int rc = 0;
    switch (k->kind) {
    case K_STR: rc = set_str(c, k, v, err, errlen); break;
    case K_LEVEL: rc = set_level(c, v, err, errlen); break;
    case K_DUP: rc = set_dup(c, v, err, errlen); break;
    case K_SYNC: rc = set_sync(c, v, err, errlen); break;
    case K_AUTH: rc = set_auth(c, k, v, err, errlen); break;
    case K_POLICY: rc = set_policy(c, v, err, errlen); break;
    case K_DBL: {
      char *end;
      errno = 0;
      double x = strtod(v, &end);
      if (errno || end == v || *end) return fail(err, errlen, "%s: \"%s\" is not a number", name, v);
      rc = set_dbl(c, k, x, err, errlen);
      break;
    }
    case K_HOLIDAYS: {
      /* the flag replaces the file's list; "" empties it */
      c->n_holidays = 0;
      char buf[1024];
      snprintf(buf, sizeof buf, "%s", v);
      for (char *save = NULL, *d = strtok_r(buf, ",", &save); d && !rc; d = strtok_r(NULL, ",", &save))
        rc = add_holiday(c, d, err, errlen);
      break;
    }
    case K_INT: {
      long n;
      if (parse_long(v, &n)) return fail(err, errlen, "%s: \"%s\" is not an integer", name, v);
      rc = set_int(c, k, n, err, errlen);
      break;
    }
    case K_AUTO: {
      /* the flags replace the file's map; "none" empties it */
      if (!auto_seen) { c->n_auto = 0; auto_seen = 1; }
      if (!strcmp(v, "none")) { c->n_auto = 0; break; }
      const char *eq2 = strchr(v, '=');
      char mod[32];
      if (!eq2 || (size_t)(eq2 - v) >= sizeof mod)
        return fail(err, errlen, "--auto-profile: \"%s\" is not MODALITY=PROFILE or none%s", v, "");
      memcpy(mod, v, (size_t)(eq2 - v));
      mod[eq2 - v] = 0;
      rc = add_auto(c, mod, eq2 + 1, err, errlen);
      break;
    }
    case K_CALLERS: {
      if (!allow_seen) { c->n_allowed = 0; allow_seen = 1; }
      const char *at = strrchr(v, '@');
      if (!at) return fail(err, errlen, "--allow: \"%s\" is not AET@HOST%s", v, "");
      char aet[64];
      size_t n = (size_t)(at - v);
      if (n >= sizeof aet) return fail(err, errlen, "--allow: bad AE title in \"%s\"%s", v, "");
      memcpy(aet, v, n);
      aet[n] = 0;
      rc = add_caller(c, aet, at + 1, err, errlen);
      break;
    }
    }
    if (rc) return rc;
  }
  return cfg_check(c, err, errlen);
}
