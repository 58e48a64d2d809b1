/* api_viewer: the web viewer's static files (see api_viewer.h). The bundle is built by make
 * (viewer/, esbuild) into $(BUILD)/viewer; this module only hands out its files, opened
 * component by component with O_NOFOLLOW below the viewer directory, so neither a link planted
 * in the bundle nor a crafted name reaches another file. The path parameter is one segment (the
 * router never gives a '/'), and "." / ".." / hidden names are refused before any open. */
#include "api_viewer.h"

#include "log.h"
#include "tp_err.h"

#include <ctype.h>
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <limits.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int api_viewer_dir(const struct cfg *cfg, char *buf, size_t n)
{
  return cfg_path_beside_self(cfg->viewer_dir, "../viewer", buf, n);
}

int api_viewer_hashed(const char *name)
{
  const char *dot = strrchr(name, '.');
  if (!dot) return 0;
  const char *dash = dot;
  while (dash > name && dash[-1] != '-') dash--;
  if (dash == name) return 0;
  size_t len = (size_t)(dot - dash);
  if (len < 8) return 0;
  for (const char *p = dash; p < dot; p++)
    if (!isdigit((unsigned char)*p) && !isupper((unsigned char)*p)) return 0;
  return 1;
}

static const char *type_of(const char *name)
{
  static const struct { const char *ext, *type; } types[] = {
    {".html", "text/html; charset=utf-8"}, {".js", "text/javascript; charset=utf-8"},
    {".css", "text/css; charset=utf-8"},   {".svg", "image/svg+xml"},
    {".png", "image/png"},                 {".json", "application/json"},
    {".map", "application/json"},          {".wasm", "application/wasm"},
  };
  const char *dot = strrchr(name, '.');
  for (size_t i = 0; dot && i < sizeof types / sizeof types[0]; i++)
    if (strcmp(dot, types[i].ext) == 0) return types[i].type;
  return "application/octet-stream";
}

/* A name we serve: not empty, no '/', not hidden (so neither "." nor ".."). */
static int plain_name(const char *s)
{
  return s && s[0] && s[0] != '.' && !strchr(s, '/') && strlen(s) < 256;
}

/* Serves sub/name (sub NULL: name directly) below the viewer directory. */
static int serve(const struct http_req *req, struct http_resp *resp, const char *sub, const char *name)
{
  char dir[4200];
  if (!plain_name(name)) return http_errorf(resp, 404, "not_found", "no such file of the viewer");
  if (api_viewer_dir(req->ctx->cfg, dir, sizeof dir) != 0)
    return http_errorf(resp, 500, "internal", "the viewer directory cannot be named");
  int dfd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0)
    return http_errorf(resp, 404, "viewer_missing",
                       "the web viewer is not installed (viewer_dir %s: %s; make builds it when npm and "
                       "viewer/node_modules exist: docs/viewer.md)",
                       dir, strerror(errno));
  int pfd = dfd;
  if (sub) {
    pfd = openat(dfd, sub, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
    close(dfd);
    if (pfd < 0) return http_errorf(resp, 404, "not_found", "no such file of the viewer");
  }
  int fd = openat(pfd, name, O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
  close(pfd);
  struct stat st;
  if (fd >= 0 && (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode))) {
    close(fd);
    fd = -1;
  }
  if (fd < 0) return http_errorf(resp, 404, "not_found", "no such file of the viewer");
  char etag[64];
  snprintf(etag, sizeof etag, "\"v%" PRIx64 "-%" PRIx64 "\"", (uint64_t)st.st_size,
           (uint64_t)st.st_mtim.tv_sec * 1000000000u + (uint64_t)st.st_mtim.tv_nsec);
  http_header_add(resp, "ETag", "%s", etag);
  http_header_add(resp, "Cache-Control", "%s",
                  sub && api_viewer_hashed(name) ? "public, max-age=31536000, immutable" : "no-cache");
  http_header_add(resp, "X-Content-Type-Options", "nosniff");
  /* the page loads nothing but its own files and talks to nothing but this server */
  if (!sub)
    http_header_add(resp, "Content-Security-Policy",
                    "default-src 'self'; img-src 'self' data: blob:; style-src 'self' 'unsafe-inline'");
  resp->fd = fd;
  resp->off = 0;
  resp->len = (int64_t)st.st_size;
  snprintf(resp->content_type, sizeof resp->content_type, "%s", type_of(name));
  /* a 304 is sent from the file's response without its body, as http_resp_file does */
  resp->status = http_etag_match(http_header(req, "If-None-Match"), etag) ? 304 : 200;
  return 0;
}

int api_viewer_index(const struct http_req *req, struct http_resp *resp)
{
  return serve(req, resp, NULL, "index.html");
}

int api_viewer_asset(const struct http_req *req, struct http_resp *resp)
{
  return serve(req, resp, "assets", http_param(req, "name"));
}
