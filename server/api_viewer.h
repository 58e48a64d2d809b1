/* api_viewer: the web viewer's static files (docs/viewer.md).
 *
 *   GET /                     the viewer's index.html        Cache-Control: no-cache
 *   GET /assets/{name}        a file of its assets/          immutable when the name is hashed
 *
 * The files come from cfg viewer_dir ("" = ../viewer from the directory of tetrapacsd: the build's
 * viewer/ beside bin/). Only index.html and plain files directly under assets/ are served: a
 * name starting with '.', a symbolic link (O_NOFOLLOW on every component below viewer_dir) or
 * anything but a regular file is 404. Every answer has an ETag (size and mtime) and honours
 * If-None-Match (304). The routes are open (HTTP_ROLE_OPEN): the page holds no patient data, and
 * every API call it makes sends the user's token. */
#ifndef API_VIEWER_H
#define API_VIEWER_H

#include "http.h"

int api_viewer_index(const struct http_req *req, struct http_resp *resp);
int api_viewer_asset(const struct http_req *req, struct http_resp *resp);

/* The directory the files are served from (cfg viewer_dir, or the default beside the binary):
 * 0, or TP_EPATH when it does not fit n bytes, TP_EIO when /proc/self/exe is unreadable. */
int api_viewer_dir(const struct cfg *cfg, char *buf, size_t n);

/* 1 if an asset name carries a content hash (esbuild's "name-XXXXXXXX.ext": a '-' followed by
 * 8 or more upper-case letters or digits before the extension), so it may be cached for ever. */
int api_viewer_hashed(const char *name);

#endif
