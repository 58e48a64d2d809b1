/* http: the HTTP side of tetrapacsd (libmicrohttpd, its own thread pool). Routing is one
 * static table {method, path pattern, handler} in http.c; each resource lives in
 * server/api_<name>.c. A pattern's "{name}" segment matches one non-empty path segment and is
 * handed to the handler (http_param). One struct per request (in http.c) owns the request body
 * (at most HTTP_BODY_MAX bytes, else 413), its parsed JSON, the handler's answer and the MHD
 * response, and is freed in the request-completed callback.
 *
 * Handlers fill a struct http_resp: a status and a JSON body (serialised by this module), or a
 * file opened with http_resp_file (sent from its descriptor, with the conditional and range
 * handling of RFC 9110 done here). Errors everywhere are {"error": {"code": "...", "message":
 * "..."}} (http_error / http_errorf). Unknown paths answer 404, a known path with another
 * method 405 with Allow; HEAD is answered wherever GET is.
 *
 * Access control (cfg http_auth token; auth.h): after routing and before the body, every
 * request but those to OPEN routes needs a valid bearer token (401, also for unknown paths
 * under /api/), and
 * the route's role decides 403. Every request is written to the access_log table off the
 * request path (alog.h) when it completes: the route's table name ("unknown" without a route),
 * the series of a /series/{uid} path (or resp->log_series), the profile ?profile= (or
 * resp->log_profile), the token's name, bytes the body bytes planned (for a file the served
 * length). */
#ifndef HTTP_H
#define HTTP_H

#include <stddef.h>
#include <stdint.h>
#include <time.h>

#include "cfg.h"
#include "idx.h"
#include "store.h"

struct jobq;
struct cJSON;

#define HTTP_BODY_MAX (1024 * 1024)  /* request bodies above this: 413 */
#define HTTP_MAX_PARAMS 4            /* "{name}" segments of one pattern */
#define HTTP_MAX_HEADERS 12          /* extra response headers of one answer (a 206 uses 8) */

/* What handlers may use (borrowed; outlives the server). */
struct http_ctx {
  const struct cfg *cfg;
  struct idx *idx;
  struct store *store;
  struct jobq *jobq;            /* the job queue; NULL: job and result routes answer 503 */
  void (*kick)(void *arg);      /* wakes the worker pool after an enqueue (any thread); may be NULL */
  void *kick_arg;               /* kick's argument (borrowed) */
  double started_at;            /* when tetrapacsd started (Unix s; health's uptime), 0 = unknown */
};

/* Path parameters of a matched pattern (values borrowed from a copy of the path that lives as
 * long as the request). */
struct http_params {
  int n;
  const char *name[HTTP_MAX_PARAMS];   /* points into the pattern (static) */
  const char *value[HTTP_MAX_PARAMS];
};

/* One request (valid during the handler call). */
struct http_req {
  const char *method;           /* as sent; "HEAD" reaches GET handlers */
  const char *path;             /* decoded path, without the query string */
  struct http_ctx *ctx;
  struct http_params params;    /* the pattern's {name} segments */
  const char *body;             /* request body (NUL-terminated) or NULL; borrowed */
  size_t body_len;
  void *conn;                   /* struct MHD_Connection (opaque to handlers: use the helpers) */
  void *impl;                   /* http.c's request (opaque) */
};

struct http_header { char name[40]; char value[256]; };

/* The handler's answer. http takes ownership of body, text and fd. */
struct http_resp {
  unsigned status;
  struct cJSON *body;           /* JSON body (owned once set), or NULL */
  char *text;                   /* a non-JSON body (malloc'ed, owned once set; see http_text), or NULL */
  size_t text_len;
  int fd;                       /* file to send (owned once set), -1 if none; see http_resp_file */
  int64_t off, len;             /* the part of fd sent */
  char content_type[64];        /* of the file or the text ("" for JSON) */
  int nheaders;
  struct http_header headers[HTTP_MAX_HEADERS];
  char log_series[65];          /* access-log series if not the path's {uid} ("" : that one) */
  char log_profile[32];         /* access-log profile if not ?profile= ("" : that one) */
};

typedef int (*http_handler)(const struct http_req *req, struct http_resp *resp);

/* Who may call a route (the route table's last column). With http_auth = token, READ needs a
 * read or admin token, ADMIN an admin token; OPEN routes (health) need none; METRICS is OPEN or
 * READ by metrics_auth. With http_auth = none every route is open. */
enum http_role { HTTP_ROLE_OPEN = 0, HTTP_ROLE_READ = 1, HTTP_ROLE_ADMIN = 2, HTTP_ROLE_METRICS = 3 };

struct http;

/* Starts listening on ctx->cfg->http_bind : http_port (a numeric IPv4 or IPv6 address; "::"
 * takes IPv4 too). With http_tls_cert and http_tls_key set it speaks HTTPS only (TLS 1.2 and
 * 1.3; both PEM files are read here: an unreadable one fails naming it). *out is stopped with
 * http_stop. */
int http_start(struct http_ctx *ctx, struct http **out, char *err, size_t errlen);
/* Stops the daemon (waits for requests in flight), flushes the access log and frees it. NULL
 * is a no-op. */
void http_stop(struct http *h);

/* ---- for handlers ---- */

/* Sets resp to status and {"error": {"code": <the status's short code>, "message": msg}}.
 * Returns 0 (so that `return http_error(...)` ends a handler). */
int http_error(struct http_resp *resp, unsigned status, const char *msg);
/* The same with an explicit short code ("invalid_uid", ...) and a formatted message. */
int http_errorf(struct http_resp *resp, unsigned status, const char *code, const char *fmt, ...)
  __attribute__((format(printf, 4, 5)));
/* Sets status and a JSON body (owned from now on; NULL: 500 out of memory). Returns 0. */
int http_json(struct http_resp *resp, unsigned status, struct cJSON *body);
/* Sets status and a text body of len bytes (malloc'ed; owned from now on, NULL: 500 out of
 * memory) sent with the given Content-Type (under 64 characters). Returns 0. */
int http_text(struct http_resp *resp, unsigned status, const char *content_type, char *text, size_t len);
/* Adds a response header (value formatted). 0, or TP_ERANGE if full or too long. */
int http_header_add(struct http_resp *resp, const char *name, const char *fmt, ...)
  __attribute__((format(printf, 3, 4)));
/* A path parameter by name; NULL if the pattern has none of that name. */
const char *http_param(const struct http_req *req, const char *name);
/* A query-string argument (decoded; borrowed for the request); NULL if absent. A key present
 * without a value ("?profile") gives "". */
const char *http_query(const struct http_req *req, const char *key);
/* Calls cb for each query-string argument in order (decoded, borrowed; a key without a value
 * gives ""); a non-zero return of cb stops the walk and is returned. */
int http_query_each(const struct http_req *req, int (*cb)(void *arg, const char *key, const char *value), void *arg);
/* A request header (borrowed for the request); NULL if absent. */
const char *http_header(const struct http_req *req, const char *name);
/* The request body parsed as JSON (cached, owned by the request): 0 and *out (NULL if the body
 * is empty), or TP_EINVAL with resp set to 400 "invalid_json" naming the byte position (0-based,
 * where cJSON stopped). A later call gives the same answer without parsing again. */
int http_body_json(const struct http_req *req, struct http_resp *resp, const struct cJSON **out);

/* What http_resp_file serves. */
struct http_file {
  const char *rel_path;         /* relative to the data directory: under "results/" (or "dicom/",
                                 * http_resp_dicom_file) */
  int64_t size;                 /* expected size (the result row's) */
  const char *hash;             /* content hash: the ETag is "<hash>" */
  double mtime;                 /* Last-Modified (Unix s) */
  const char *content_type;
  const char *filename;         /* Content-Disposition: attachment; filename="..." */
};

/* Answers with a file of the data directory: opens f->rel_path below DATA/results without
 * following any symbolic link, checks it is a regular file of f->size bytes, and sets resp to
 * 200 (whole), 206 (one satisfiable Range, If-Range honoured), 304 (If-None-Match or
 * If-Modified-Since), or 416; with ETag, Last-Modified, Accept-Ranges and Content-Disposition.
 * A path outside results/ is 500 (a bug: never served); a missing file or one of another size
 * (being replaced) is 503 with Retry-After: 1. Returns 0. */
int http_resp_file(const struct http_req *req, struct http_resp *resp, const struct http_file *f);
/* The same for a stored instance: f->rel_path must be below DATA/dicom (else 500); a missing
 * file or one of another size is 503 file_replaced with Retry-After: 1. */
int http_resp_dicom_file(const struct http_req *req, struct http_resp *resp, const struct http_file *f);

/* ---- pure helpers (no socket; unit-tested) ---- */

/* The path pattern of the route table's i-th line; NULL past the last. */
const char *http_route_pattern(size_t i);
/* Matches a path against a pattern ("/api/v1/jobs/{id}"); 1 and *out filled (values point into
 * path, which is modified: each parameter's segment gets its NUL), or 0 (path unchanged). */
int http_route_match(const char *pattern, char *path, struct http_params *out);

enum http_range { HTTP_RANGE_NONE = 0, HTTP_RANGE_ONE = 1, HTTP_RANGE_UNSAT = 2 };
/* A Range header against a representation of size bytes (RFC 9110 14.2): HTTP_RANGE_ONE and
 * the inclusive [*first, *last] for one satisfiable range; HTTP_RANGE_UNSAT (416) when no
 * range is satisfiable; HTTP_RANGE_NONE (serve the whole) for no header, a syntax error, a
 * unit other than bytes, or several ranges (not served as multipart). */
enum http_range http_range_parse(const char *hdr, int64_t size, int64_t *first, int64_t *last);
/* 1 if an If-None-Match value ("*", or a list of entity tags, weak or strong) matches etag (a
 * quoted strong tag) by the weak comparison; 0 otherwise. */
int http_etag_match(const char *if_none_match, const char *etag);
/* 1 if an If-Range value holds the validator: an entity tag by the strong comparison (a weak
 * tag never matches), or an HTTP date equal to last_modified. */
int http_if_range_ok(const char *if_range, const char *etag, time_t last_modified);
/* IMF-fixdate of t ("Sun, 06 Nov 1994 08:49:37 GMT", 29 characters + NUL; n >= 30). */
void http_date_format(time_t t, char *buf, size_t n);
/* Parses an HTTP date (IMF-fixdate, or the obsolete RFC 850 and asctime forms): 0 and *out,
 * or -1. */
int http_date_parse(const char *s, time_t *out);

#endif
