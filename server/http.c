/* http: libmicrohttpd daemon and the route table (see http.h). The daemon runs its own
 * polling thread and a small thread pool; handlers run on those threads, never on the libuv
 * loop. */
#include "http.h"

#include "api_health.h"
#include "log.h"
#include "tp_err.h"

#include <arpa/inet.h>
#include <cjson/cJSON.h>
#include <microhttpd.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct route {
  const char *method;
  const char *path;
  http_handler handler;
};

/* The REST API grows here: one line per {method, path}, one file per resource. */
static const struct route routes[] = {
  {"GET", "/api/v1/health", api_health_get},
};
#define NROUTES (sizeof routes / sizeof routes[0])

struct http {
  struct MHD_Daemon *d;
  struct http_ctx *ctx;
};

int http_error(struct http_resp *resp, unsigned status, const char *msg)
{
  resp->status = status;
  resp->body = cJSON_CreateObject();
  if (resp->body) cJSON_AddStringToObject(resp->body, "error", msg);
  return 0;
}

static enum MHD_Result send_json(struct MHD_Connection *c, struct http_resp *r, const char *allow)
{
  char *text = r->body ? cJSON_PrintUnformatted(r->body) : NULL;
  cJSON_Delete(r->body);
  r->body = NULL;
  if (!text) {
    static const char oom[] = "{\"error\":\"out of memory\"}";
    text = strdup(oom);
    r->status = 500;
    if (!text) return MHD_NO;
  }
  size_t n = strlen(text);
  struct MHD_Response *resp = MHD_create_response_from_buffer(n, text, MHD_RESPMEM_MUST_FREE);
  if (!resp) { free(text); return MHD_NO; }
  MHD_add_response_header(resp, "Content-Type", "application/json");
  if (allow) MHD_add_response_header(resp, "Allow", allow);
  enum MHD_Result ret = MHD_queue_response(c, r->status, resp);
  MHD_destroy_response(resp);
  return ret;
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *c, const char *url,
                                  const char *method, const char *version, const char *upload,
                                  size_t *upload_size, void **con_cls)
{
  (void)version;
  (void)upload;
  struct http *h = cls;
  /* first call for a request: headers only; answer on the second (after any body) */
  if (*con_cls == NULL) { *con_cls = (void *)1; return MHD_YES; }
  if (*upload_size) { *upload_size = 0; return MHD_YES; }  /* no resource takes a body yet */
  struct http_resp r = {0, NULL};
  struct http_req q = {method, url, h->ctx};
  char allow[64] = "";
  int path_seen = 0;
  for (size_t i = 0; i < NROUTES; i++) {
    if (strcmp(routes[i].path, url) != 0) continue;
    path_seen = 1;
    if (strlen(allow) + strlen(routes[i].method) + 3 < sizeof allow) {
      if (*allow) strcat(allow, ", ");
      strcat(allow, routes[i].method);
    }
    if (strcmp(routes[i].method, method) == 0) {
      routes[i].handler(&q, &r);
      if (!r.status) r.status = 500;
      log_debug("http", "request method=%s path=%s status=%u", method, url, r.status);
      return send_json(c, &r, NULL);
    }
  }
  if (path_seen) {
    http_error(&r, 405, "method not allowed");
    log_debug("http", "request method=%s path=%s status=405", method, url);
    return send_json(c, &r, allow);
  }
  http_error(&r, 404, "no such resource");
  log_debug("http", "request method=%s path=%s status=404", method, url);
  return send_json(c, &r, NULL);
}

static void on_mhd_log(void *cls, const char *fmt, va_list ap)
{
  (void)cls;
  char buf[512];
  vsnprintf(buf, sizeof buf, fmt, ap);
  log_warn("http", "libmicrohttpd: %s", buf);
}

int http_start(struct http_ctx *ctx, struct http **out, char *err, size_t errlen)
{
  *out = NULL;
  struct http *h = calloc(1, sizeof *h);
  if (!h) return TP_ENOMEM;
  h->ctx = ctx;
  struct sockaddr_in sa;
  memset(&sa, 0, sizeof sa);
  sa.sin_family = AF_INET;
  sa.sin_port = htons((uint16_t)ctx->cfg->http_port);
  if (inet_pton(AF_INET, ctx->cfg->bind, &sa.sin_addr) != 1) {
    snprintf(err, errlen, "bind: bad address %s", ctx->cfg->bind);
    free(h);
    return TP_ECONFIG;
  }
  h->d = MHD_start_daemon(MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_ERROR_LOG | MHD_USE_EPOLL,
                          (uint16_t)ctx->cfg->http_port, NULL, NULL, on_request, h,
                          MHD_OPTION_EXTERNAL_LOGGER, on_mhd_log, NULL,
                          MHD_OPTION_SOCK_ADDR, (struct sockaddr *)&sa,
                          MHD_OPTION_THREAD_POOL_SIZE, (unsigned int)4,
                          MHD_OPTION_CONNECTION_TIMEOUT, (unsigned int)30,
                          MHD_OPTION_END);
  if (!h->d) {
    snprintf(err, errlen, "cannot listen on %s:%d (port in use?)", ctx->cfg->bind, ctx->cfg->http_port);
    free(h);
    return TP_EIO;
  }
  *out = h;
  return 0;
}

void http_stop(struct http *h)
{
  if (!h) return;
  MHD_stop_daemon(h->d);
  free(h);
}
