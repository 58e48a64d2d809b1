/* wevent: the worker's JSON lines (wevent.h), written by `tetrapacs-worker run` and parsed by the
 * server's worker pool. Schema: proto/worker-events.schema.json.
 *
 * DESIGN: the parser trusts nothing: a line is length-checked before it is copied, must be one
 * JSON object without an embedded NUL, with a known "event", exactly the keys of that event (an
 * unknown key is a protocol error, as is a missing one), numbers finite and in range, strings
 * shorter than the fields that keep them (never truncated: a cut hash or name would be a
 * different file). The writer refuses what the parser would refuse, so a line it writes always
 * parses back to the same event. */
#include "wevent.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "tp_err.h"

static const char *const kind_names[] = {"start", "stage", "progress", "stage_done", "warning",
                                         "result", "error"};
static const char *const stage_names[] = {"volume", "segment", "surface", "remesh", "tetrahedra",
                                          "check", "write", NULL};
static const char *const file_kinds[] = {"mask", "mesh", "report", "volume", NULL};

const char *wevent_kind_name(enum wevent_kind k)
{
  return (unsigned)k < sizeof kind_names / sizeof kind_names[0] ? kind_names[k] : "?";
}

static int in_list(const char *s, const char *const *list)
{
  for (int i = 0; list[i]; i++)
    if (!strcmp(s, list[i])) return 1;
  return 0;
}

/* The keys each event carries besides "event" and "job": required ones, then optional ones. */
struct shape {
  const char *req[6];
  const char *opt[3];
};
static const struct shape shapes[] = {
  [WEV_START] = {{"pid", "version"}, {0}},
  [WEV_STAGE] = {{"stage"}, {0}},
  [WEV_PROGRESS] = {{"stage", "fraction"}, {0}},
  [WEV_STAGE_DONE] = {{"stage", "seconds"}, {"figures"}},
  [WEV_WARNING] = {{"stage", "message"}, {0}},
  [WEV_RESULT] = {{"seconds", "degraded", "files"}, {0}},
  [WEV_ERROR] = {{"code", "exit", "message"}, {"stage"}},
};

static int has_key(const char *const *keys, int n, const char *k)
{
  for (int i = 0; i < n && keys[i]; i++)
    if (!strcmp(keys[i], k)) return 1;
  return 0;
}

static int get_str(const cJSON *o, const char *key, char *dst, size_t cap, char *err, size_t errlen)
{
  const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, key);
  if (!cJSON_IsString(v)) return tp_fail(err, errlen, TP_EINVAL, "\"%s\": not a string", key);
  size_t n = strlen(v->valuestring);
  if (n >= cap) return tp_fail(err, errlen, TP_EINVAL, "\"%s\": longer than %zu bytes", key, cap - 1);
  memcpy(dst, v->valuestring, n + 1);
  return 0;
}

static int get_num(const cJSON *o, const char *key, double lo, double hi, int integral, double *out,
                   char *err, size_t errlen)
{
  const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, key);
  double x = cJSON_IsNumber(v) ? v->valuedouble : NAN;
  if (!isfinite(x) || x < lo || x > hi || (integral && x != floor(x)))
    return tp_fail(err, errlen, TP_EINVAL, "\"%s\": not %s in %g..%g", key, integral ? "an integer" : "a number",
                   lo, hi);
  *out = x;
  return 0;
}

static int parse_file(const cJSON *f, struct wevent_file *wf, char *err, size_t errlen)
{
  static const char *const keys[] = {"kind", "name", "size", "hash"};
  if (!cJSON_IsObject(f)) return tp_fail(err, errlen, TP_EINVAL, "files: an entry is not an object");
  for (const cJSON *c = f->child; c; c = c->next)
    if (!has_key(keys, 4, c->string)) return tp_fail(err, errlen, TP_EINVAL, "files: unknown key");
  int rc;
  double x;
  if ((rc = get_str(f, "kind", wf->kind, sizeof wf->kind, err, errlen)) ||
      (rc = get_str(f, "name", wf->name, sizeof wf->name, err, errlen)) ||
      (rc = get_str(f, "hash", wf->hash, sizeof wf->hash, err, errlen)) ||
      (rc = get_num(f, "size", 0, 9007199254740991.0, 1, &x, err, errlen)))
    return rc;
  wf->size = (int64_t)x;
  if (!in_list(wf->kind, file_kinds)) return tp_fail(err, errlen, TP_EINVAL, "files: unknown kind");
  if (!wf->name[0] || strchr(wf->name, '/') || !strcmp(wf->name, ".") || !strcmp(wf->name, ".."))
    return tp_fail(err, errlen, TP_EINVAL, "files: name is not a plain file name");
  if (strlen(wf->hash) != 32 || strspn(wf->hash, "0123456789abcdef") != 32)
    return tp_fail(err, errlen, TP_EINVAL, "files: hash is not 32 lower-case hex digits");
  return 0;
}

static int parse_obj(const cJSON *o, struct wevent *ev, char *err, size_t errlen)
{
  if (!cJSON_IsObject(o)) return tp_fail(err, errlen, TP_EINVAL, "not a JSON object");
  const cJSON *e = cJSON_GetObjectItemCaseSensitive(o, "event");
  if (!cJSON_IsString(e)) return tp_fail(err, errlen, TP_EINVAL, "\"event\" missing or not a string");
  int k = -1;
  for (int i = 0; i < (int)(sizeof kind_names / sizeof kind_names[0]); i++)
    if (!strcmp(e->valuestring, kind_names[i])) k = i;
  if (k < 0) return tp_fail(err, errlen, TP_EINVAL, "unknown event \"%.32s\"", e->valuestring);
  ev->kind = (enum wevent_kind)k;
  const struct shape *sh = &shapes[k];
  for (const cJSON *c = o->child; c; c = c->next) {
    if (!c->string) return tp_fail(err, errlen, TP_EINVAL, "a member without a name");
    if (strcmp(c->string, "event") && strcmp(c->string, "job") && !has_key(sh->req, 6, c->string) &&
        !has_key(sh->opt, 3, c->string))
      return tp_fail(err, errlen, TP_EINVAL, "%s: unknown key \"%.32s\"", kind_names[k], c->string);
    for (const cJSON *d = c->next; d; d = d->next)
      if (d->string && !strcmp(d->string, c->string))
        return tp_fail(err, errlen, TP_EINVAL, "duplicate key \"%.32s\"", c->string);
  }
  for (int i = 0; i < 6 && sh->req[i]; i++)
    if (!cJSON_GetObjectItemCaseSensitive(o, sh->req[i]))
      return tp_fail(err, errlen, TP_EINVAL, "%s: \"%s\" missing", kind_names[k], sh->req[i]);
  double x;
  int rc;
  /* job 0 only on an error line: a spec too broken to name its job */
  if ((rc = get_num(o, "job", k == WEV_ERROR ? 0 : 1, 9007199254740991.0, 1, &x, err, errlen))) return rc;
  ev->job_id = (int64_t)x;
  if (cJSON_GetObjectItemCaseSensitive(o, "stage")) {
    if ((rc = get_str(o, "stage", ev->stage, sizeof ev->stage, err, errlen))) return rc;
    if (!in_list(ev->stage, stage_names) && !(k == WEV_ERROR && !ev->stage[0]))
      return tp_fail(err, errlen, TP_EINVAL, "unknown stage \"%s\"", ev->stage);
  }
  switch (ev->kind) {
  case WEV_START:
    if ((rc = get_num(o, "pid", 1, 4194304, 1, &x, err, errlen))) return rc;
    ev->pid = (long)x;
    return get_str(o, "version", ev->version, sizeof ev->version, err, errlen);
  case WEV_STAGE:
    return 0;
  case WEV_PROGRESS:
    return get_num(o, "fraction", 0, 1, 0, &ev->fraction, err, errlen);
  case WEV_STAGE_DONE: {
    const cJSON *f = cJSON_GetObjectItemCaseSensitive(o, "figures");
    if (f && !cJSON_IsObject(f)) return tp_fail(err, errlen, TP_EINVAL, "\"figures\": not an object");
    return get_num(o, "seconds", 0, 1e9, 0, &ev->seconds, err, errlen);
  }
  case WEV_WARNING:
    return get_str(o, "message", ev->message, sizeof ev->message, err, errlen);
  case WEV_RESULT: {
    if ((rc = get_num(o, "seconds", 0, 1e9, 0, &ev->seconds, err, errlen))) return rc;
    const cJSON *d = cJSON_GetObjectItemCaseSensitive(o, "degraded");
    if (!cJSON_IsBool(d)) return tp_fail(err, errlen, TP_EINVAL, "\"degraded\": not true or false");
    ev->degraded = cJSON_IsTrue(d);
    const cJSON *fs = cJSON_GetObjectItemCaseSensitive(o, "files");
    if (!cJSON_IsArray(fs)) return tp_fail(err, errlen, TP_EINVAL, "\"files\": not an array");
    for (const cJSON *f = fs->child; f; f = f->next) {
      if (ev->nfiles >= WEVENT_MAX_FILES)
        return tp_fail(err, errlen, TP_EINVAL, "\"files\": more than %d", WEVENT_MAX_FILES);
      if ((rc = parse_file(f, &ev->files[ev->nfiles], err, errlen))) return rc;
      ev->nfiles++;
    }
    return 0;
  }
  case WEV_ERROR:
    if ((rc = get_str(o, "code", ev->code, sizeof ev->code, err, errlen))) return rc;
    if (strncmp(ev->code, "TP_E", 4) || !ev->code[4] || strspn(ev->code + 4, "ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789") !=
                                                            strlen(ev->code + 4))
      return tp_fail(err, errlen, TP_EINVAL, "\"code\": not a TP_E... name");
    if ((rc = get_num(o, "exit", 1, 255, 1, &x, err, errlen))) return rc;
    ev->exit_status = (int)x;
    return get_str(o, "message", ev->message, sizeof ev->message, err, errlen);
  }
  return tp_fail(err, errlen, TP_EINVAL, "unknown event");
}

int wevent_parse(const char *line, size_t len, struct wevent *out, char *err, size_t errlen)
{
  memset(out, 0, sizeof *out);
  if (!line) return tp_fail(err, errlen, TP_EINVAL, "no line");
  if (len > WEVENT_LINE_MAX) return tp_fail(err, errlen, TP_EINVAL, "line longer than %d bytes", WEVENT_LINE_MAX);
  if (memchr(line, 0, len)) return tp_fail(err, errlen, TP_EINVAL, "NUL byte in the line");
  if (memchr(line, '\n', len)) return tp_fail(err, errlen, TP_EINVAL, "newline inside the line");
  /* cJSON cuts a string at an escaped NUL: refuse the escape (each backslash consumes one char) */
  for (size_t i = 0; i + 1 < len; i++)
    if (line[i] == '\\') {
      if (line[i + 1] == 'u' && i + 5 < len && !memcmp(line + i + 2, "0000", 4))
        return tp_fail(err, errlen, TP_EINVAL, "\\u0000 in a string");
      i++;
    }
  const char *end = NULL;
  cJSON *o = cJSON_ParseWithLengthOpts(line, len, &end, 0);
  if (!o) return tp_fail(err, errlen, TP_EINVAL, "not JSON");
  while (end && end < line + len && (*end == ' ' || *end == '\t' || *end == '\r')) end++;
  int rc = end != line + len ? tp_fail(err, errlen, TP_EINVAL, "text after the JSON object")
                             : parse_obj(o, out, err, errlen);
  cJSON_Delete(o);
  if (rc) {
    int k = out->kind;
    memset(out, 0, sizeof *out);
    out->kind = (enum wevent_kind)k;
  }
  return rc;
}

/* ---- writing ---- */

/* A number as exact text: cJSON's own printer accepts a 15-digit form within a relative
 * DBL_EPSILON, which turns 2^53 - 1 into 2^53 - 2 and moves some fractions by an ulp. */
static int add_num(cJSON *o, const char *k, double x)
{
  char t[40];
  if (!isfinite(x)) return -1;
  if (x == floor(x) && fabs(x) < 9007199254740992.0) snprintf(t, sizeof t, "%.0f", x == 0 ? 0.0 : x);
  else
    for (int prec = 15; prec <= 17; prec++) {
      snprintf(t, sizeof t, "%.*g", prec, x);
      if (strtod(t, NULL) == x) break;
    }
  return cJSON_AddRawToObject(o, k, t) ? 0 : -1;
}

static int fits(const char *s, size_t cap)
{
  return memchr(s, 0, cap) != NULL;
}

int wevent_write(FILE *f, const struct wevent *ev, const cJSON *figures)
{
  if ((unsigned)ev->kind > WEV_ERROR || ev->job_id < (ev->kind == WEV_ERROR ? 0 : 1)) return TP_EINVAL;
  cJSON *o = cJSON_CreateObject();
  int bad = !o;
  if (!bad) {
    bad |= !cJSON_AddStringToObject(o, "event", kind_names[ev->kind]);
    bad |= add_num(o, "job", (double)ev->job_id);
  }
  int has_stage = ev->kind == WEV_STAGE || ev->kind == WEV_PROGRESS || ev->kind == WEV_STAGE_DONE ||
                  ev->kind == WEV_WARNING || (ev->kind == WEV_ERROR && ev->stage[0]);
  if (!bad && has_stage) {
    bad |= !fits(ev->stage, sizeof ev->stage) || !in_list(ev->stage, stage_names);
    bad |= bad || !cJSON_AddStringToObject(o, "stage", ev->stage);
  }
  if (!bad) switch (ev->kind) {
    case WEV_START:
      bad |= ev->pid < 1 || add_num(o, "pid", (double)ev->pid) || !fits(ev->version, sizeof ev->version) ||
             !cJSON_AddStringToObject(o, "version", ev->version);
      break;
    case WEV_STAGE:
      break;
    case WEV_PROGRESS:
      bad |= !(ev->fraction >= 0 && ev->fraction <= 1) || add_num(o, "fraction", ev->fraction);
      break;
    case WEV_STAGE_DONE:
      bad |= !(ev->seconds >= 0) || add_num(o, "seconds", ev->seconds);
      if (!bad && figures) {
        cJSON *d = cJSON_IsObject(figures) ? cJSON_Duplicate(figures, 1) : NULL;
        bad |= !d;
        if (d) cJSON_AddItemToObject(o, "figures", d);
      }
      break;
    case WEV_WARNING:
      bad |= !fits(ev->message, sizeof ev->message) || !cJSON_AddStringToObject(o, "message", ev->message);
      break;
    case WEV_RESULT: {
      bad |= !(ev->seconds >= 0) || add_num(o, "seconds", ev->seconds) ||
             !cJSON_AddBoolToObject(o, "degraded", ev->degraded != 0);
      cJSON *a = bad ? NULL : cJSON_AddArrayToObject(o, "files");
      bad |= !a || ev->nfiles < 0 || ev->nfiles > WEVENT_MAX_FILES;
      for (int i = 0; !bad && i < ev->nfiles; i++) {
        const struct wevent_file *wf = &ev->files[i];
        cJSON *e = cJSON_CreateObject();
        bad |= !e;
        if (e) cJSON_AddItemToArray(a, e);
        bad |= bad || !fits(wf->kind, sizeof wf->kind) || !fits(wf->name, sizeof wf->name) ||
               !fits(wf->hash, sizeof wf->hash) || wf->size < 0 ||
               !cJSON_AddStringToObject(e, "kind", wf->kind) || !cJSON_AddStringToObject(e, "name", wf->name) ||
               add_num(e, "size", (double)wf->size) || !cJSON_AddStringToObject(e, "hash", wf->hash);
      }
      break;
    }
    case WEV_ERROR:
      bad |= !fits(ev->code, sizeof ev->code) || !fits(ev->message, sizeof ev->message) ||
             ev->exit_status < 1 || ev->exit_status > 255 || !cJSON_AddStringToObject(o, "code", ev->code) ||
             add_num(o, "exit", ev->exit_status) || !cJSON_AddStringToObject(o, "message", ev->message);
      break;
    }
  char *txt = bad ? NULL : cJSON_PrintUnformatted(o);
  cJSON_Delete(o);
  if (!txt) return bad && o ? TP_EINVAL : TP_ENOMEM;
  size_t n = strlen(txt);
  int rc = 0;
  if (n > WEVENT_LINE_MAX) rc = TP_EINVAL;
  else if (fwrite(txt, 1, n, f) != n || fputc('\n', f) == EOF || fflush(f)) rc = TP_EIO;
  free(txt);
  return rc;
}
