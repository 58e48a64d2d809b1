/* http: the HTTP side of tetrapacsd (libmicrohttpd, its own thread pool). Routing is one
 * static table {method, path, handler} in http.c; each resource lives in server/api_<name>.c.
 * Handlers fill a JSON response; the module serialises it, sets Content-Type and frees it.
 * Unknown paths answer 404 {"error": ...}, a known path with another method 405. */
#ifndef HTTP_H
#define HTTP_H

#include <stddef.h>

#include "cfg.h"
#include "idx.h"
#include "store.h"

/* What handlers may use (borrowed; outlives the server). */
struct http_ctx {
  const struct cfg *cfg;
  struct idx *idx;
  struct store *store;
};

struct cJSON;

/* One request (valid during the handler call). */
struct http_req {
  const char *method;
  const char *path;
  struct http_ctx *ctx;
};

/* The handler's answer: status and a JSON body that http takes ownership of. */
struct http_resp {
  unsigned status;
  struct cJSON *body;
};

typedef int (*http_handler)(const struct http_req *req, struct http_resp *resp);

struct http;

/* Starts listening on ctx->cfg->bind : http_port. *out is stopped with http_stop. */
int http_start(struct http_ctx *ctx, struct http **out, char *err, size_t errlen);
/* Stops the daemon (waits for requests in flight) and frees it. NULL is a no-op. */
void http_stop(struct http *h);
/* Sets resp to {"error": msg} with status (helper for handlers). */
int http_error(struct http_resp *resp, unsigned status, const char *msg);

#endif
