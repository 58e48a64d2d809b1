/* jobspec: parsing, validation and writing of the job specification (jobspec.h). The schema
 * proto/job.schema.json describes the same rules; this file is the one that enforces them, for
 * the server (a client's POST .../jobs params) and the worker (`run JOB.json`) alike.
 *
 * DESIGN: validation walks the parsed cJSON tree with a path string ("params.lbf.sigma") so that
 * every refusal names its field. Every object is closed: a key not in its table is an error (a
 * misspelt "sigm" must not silently run with the default). A JSON string escape \u0000 is refused
 * on the raw text before parsing, because cJSON would cut the string there and a file name "a\0b"
 * would be read as "a". The canonical params text (the key of one active job per series, profile
 * and params) prints numbers by value: an integral value below 2^53 as an integer, any other as
 * the shortest %.{15,16,17}g that reads back to the same double, so 1, 1.0 and 1e0 are one key. */
#include "jobspec.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tp_err.h"

#define PATH_MAXLEN 4096 /* series_dir, output_dir */
#define NAME_MAXLEN 255  /* one file name */
#define FILES_MAX 100000
#define JOB_ID_MAX 9007199254740991.0 /* 2^53 - 1: exact in a JSON number */

static const char *const profiles[] = {"ct-bone", "ct-organ", "mr-brain", "generic", NULL};
/* seg.c's method names (the `segment --method` values) */
static const char *const methods[] = {"lbf",   "lbf-const", "kmeans",   "fcm", "kfcm", "flicm", "aco", "mrf",
                                      "otsu",  "kapur",     "fwe",      "cheng", "region", "watershed", "graphcut",
                                      NULL};
/* those that take the seed (seg.h: seg_method_is_seeded) */
static const char *const seeded_methods[] = {"region", "watershed", "graphcut", NULL};

const char *const *jobspec_profiles(void)
{
  return profiles;
}

int jobspec_profile_known(const char *name)
{
  for (int i = 0; name && profiles[i]; i++)
    if (!strcmp(name, profiles[i])) return 1;
  return 0;
}

static int bad(char *err, size_t errlen, const char *path, const char *fmt, ...)
  __attribute__((format(printf, 4, 5)));
static int bad(char *err, size_t errlen, const char *path, const char *fmt, ...)
{
  if (err && errlen) {
    int n = snprintf(err, errlen, "%s: ", path);
    if (n >= 0 && (size_t)n < errlen) {
      va_list ap;
      va_start(ap, fmt);
      vsnprintf(err + n, errlen - (size_t)n, fmt, ap);
      va_end(ap);
    }
  }
  return TP_EJOB;
}

/* Keys of obj must all be in keys (NULL-terminated). */
static int closed(const cJSON *obj, const char *const *keys, const char *path, char *err, size_t errlen)
{
  for (const cJSON *c = obj->child; c; c = c->next) {
    int ok = 0;
    for (int i = 0; keys[i] && !ok; i++) ok = c->string && !strcmp(c->string, keys[i]);
    if (!ok) {
      char p[256];
      snprintf(p, sizeof p, "%s%s%.64s", path, path[0] ? "." : "", c->string ? c->string : "?");
      return bad(err, errlen, p, "unknown key");
    }
    for (const cJSON *d = c->next; d; d = d->next)
      if (c->string && d->string && !strcmp(c->string, d->string))
        return bad(err, errlen, path[0] ? path : "spec", "duplicate key \"%.64s\"", c->string);
  }
  return 0;
}

static int num_in(const cJSON *v, double lo, double hi, int integral, double *out)
{
  if (!cJSON_IsNumber(v)) return -1;
  double x = v->valuedouble;
  if (!isfinite(x) || x < lo || x > hi || (integral && x != floor(x))) return -1;
  *out = x;
  return 0;
}

/* ---- params ---- */

struct numkey {
  const char *key;
  double lo, hi;
  int integral;
};

static const struct numkey lbf_keys[] = {
  {"sigma", 0.1, 50, 0},       {"lambda", 1e-6, 100, 0}, {"nu", 0, 1e4, 0},
  {"mu", 0, 10, 0},            {"tau0", 0, 10, 0},       {"eps", 0.1, 2.5, 0},
  {"max_iter", 0, 10000, 1},   {"conv_tol", 0, 1, 0},    {"conv_window", 1, 1000, 1},
  {"fit_prior", 0, 1, 0},      {"fit_shrink", 0, 10, 0}, {NULL, 0, 0, 0},
};
/* the ranges `tetrapacs-worker mesh` enforces on its options */
static const struct numkey mesh_keys[] = {
  {"label", 0, 255, 1},      {"edge_mm", 0, 1000, 0},   {"radius_edge", 0, 100, 0},
  {"min_dihedral", 0, 30, 0}, {"max_steiner", 1, 1e9, 1}, {NULL, 0, 0, 0},
};
/* params.mesh.clean: struct clean_opts (worker/seg/clean.h), the ranges of `mesh`'s cleaning
 * options; absent keys keep the profile's thresholds */
static const struct numkey clean_keys[] = {
  {"min_component_mm3", 0, 1e9, 0}, {"close_mm", 0, 50, 0}, {"open_mm", 0, 50, 0},
  {"max_piece_mm3", 0, 1e9, 0},     {NULL, 0, 0, 0},
};
static const char *const lbf_bools[] = {"coarse", NULL};
static const char *const clean_bools[] = {"enabled", "fill_cavities", NULL};

static int in_list(const char *const *list, const char *s)
{
  for (int i = 0; list && s && list[i]; i++)
    if (!strcmp(list[i], s)) return 1;
  return 0;
}

/* An object of numbers (keys), booleans (bools, may be NULL) and at most one nested object (sub,
 * may be NULL: its key is let through here, its value checked by the caller). */
static int check_numobj(const cJSON *o, const struct numkey *keys, const char *const *bools, const char *sub,
                        const char *path, char *err, size_t errlen)
{
  if (!cJSON_IsObject(o)) return bad(err, errlen, path, "must be an object");
  for (const cJSON *c = o->child; c; c = c->next) {
    char p[128];
    snprintf(p, sizeof p, "%s.%.64s", path, c->string ? c->string : "?");
    for (const cJSON *d = c->next; d; d = d->next)
      if (c->string && d->string && !strcmp(d->string, c->string)) return bad(err, errlen, p, "duplicate key");
    if (in_list(bools, c->string)) {
      if (!cJSON_IsBool(c)) return bad(err, errlen, p, "must be true or false");
      continue;
    }
    if (sub && c->string && !strcmp(c->string, sub)) continue;
    const struct numkey *k = keys;
    while (k->key && strcmp(k->key, c->string ? c->string : "")) k++;
    if (!k->key) return bad(err, errlen, p, "unknown key");
    double x;
    if (num_in(c, k->lo, k->hi, k->integral, &x))
      return bad(err, errlen, p, "must be %s in %g..%g", k->integral ? "an integer" : "a number", k->lo,
                 k->hi);
  }
  return 0;
}

int jobspec_check_params(const char *profile, const cJSON *params, char *err, size_t errlen)
{
  if (!jobspec_profile_known(profile)) {
    if (err && errlen) snprintf(err, errlen, "profile: unknown profile \"%.40s\"", profile ? profile : "");
    return TP_EPROFILE;
  }
  if (!params) params = NULL;
  if (params && !cJSON_IsObject(params)) return bad(err, errlen, "params", "must be an object");
  static const char *const keys[] = {"seed_mm", "lbf", "mesh", "method", NULL};
  int rc;
  if (params && (rc = closed(params, keys, "params", err, errlen))) return rc;
  const cJSON *seed = params ? cJSON_GetObjectItemCaseSensitive(params, "seed_mm") : NULL;
  if (seed) {
    double x;
    if (!cJSON_IsArray(seed) || cJSON_GetArraySize(seed) != 3)
      return bad(err, errlen, "params.seed_mm", "must be an array of 3 numbers (patient LPS mm)");
    for (const cJSON *c = seed->child; c; c = c->next)
      if (num_in(c, -1e6, 1e6, 0, &x))
        return bad(err, errlen, "params.seed_mm", "must be 3 finite numbers in -1e6..1e6 (LPS mm)");
  } else if (!strcmp(profile, "ct-organ"))
    return bad(err, errlen, "params.seed_mm", "required for profile ct-organ");
  const cJSON *m = params ? cJSON_GetObjectItemCaseSensitive(params, "method") : NULL;
  if (m) {
    int ok = 0;
    for (int i = 0; cJSON_IsString(m) && methods[i] && !ok; i++) ok = !strcmp(m->valuestring, methods[i]);
    if (!ok) {
      char list[256] = "";
      for (int i = 0; methods[i]; i++)
        snprintf(list + strlen(list), sizeof list - strlen(list), "%s%s", i ? ", " : "", methods[i]);
      return bad(err, errlen, "params.method", "must be one of %s", list);
    }
    for (int i = 0; seeded_methods[i]; i++)
      if (!strcmp(m->valuestring, seeded_methods[i]) && !seed)
        return bad(err, errlen, "params.seed_mm", "required for method %s", seeded_methods[i]);
  }
  const cJSON *l = params ? cJSON_GetObjectItemCaseSensitive(params, "lbf") : NULL;
  if (l && (rc = check_numobj(l, lbf_keys, lbf_bools, NULL, "params.lbf", err, errlen))) return rc;
  const cJSON *ms = params ? cJSON_GetObjectItemCaseSensitive(params, "mesh") : NULL;
  if (ms && (rc = check_numobj(ms, mesh_keys, NULL, "clean", "params.mesh", err, errlen))) return rc;
  const cJSON *cl = ms ? cJSON_GetObjectItemCaseSensitive(ms, "clean") : NULL;
  if (cl && (rc = check_numobj(cl, clean_keys, clean_bools, NULL, "params.mesh.clean", err, errlen))) return rc;
  return 0;
}

/* ---- canonical text ---- */

struct buf {
  char *p;
  size_t n, cap;
  int oom;
};

static void put(struct buf *b, const char *s, size_t n)
{
  if (b->oom) return;
  if (b->n + n + 1 > b->cap) {
    size_t cap = b->cap ? b->cap : 64;
    while (b->n + n + 1 > cap) cap *= 2;
    char *q = realloc(b->p, cap);
    if (!q) {
      b->oom = 1;
      return;
    }
    b->p = q;
    b->cap = cap;
  }
  memcpy(b->p + b->n, s, n);
  b->n += n;
  b->p[b->n] = 0;
}

static void puts_(struct buf *b, const char *s)
{
  put(b, s, strlen(s));
}

static void put_string(struct buf *b, const char *s)
{
  put(b, "\"", 1);
  for (const unsigned char *c = (const unsigned char *)s; *c; c++) {
    char e[8];
    if (*c == '"' || *c == '\\') {
      e[0] = '\\';
      e[1] = (char)*c;
      put(b, e, 2);
    } else if (*c < 0x20) {
      snprintf(e, sizeof e, "\\u%04x", *c);
      put(b, e, 6);
    } else put(b, (const char *)c, 1);
  }
  put(b, "\"", 1);
}

static void put_number(struct buf *b, double x)
{
  char t[40];
  if (!isfinite(x)) snprintf(t, sizeof t, "null");
  else if (x == floor(x) && fabs(x) < 9007199254740992.0) snprintf(t, sizeof t, "%.0f", x == 0 ? 0.0 : x);
  else
    for (int prec = 15; prec <= 17; prec++) {
      snprintf(t, sizeof t, "%.*g", prec, x);
      if (strtod(t, NULL) == x) break;
    }
  puts_(b, t);
}

static int cmp_key(const void *a, const void *b)
{
  const cJSON *x = *(const cJSON *const *)a, *y = *(const cJSON *const *)b;
  return strcmp(x->string ? x->string : "", y->string ? y->string : "");
}

static void put_canon(struct buf *b, const cJSON *v, int depth)
{
  if (depth > 64) {
    b->oom = 1; /* validated params are 4 deep (params.mesh.clean.x); anything deeper is refused rather than recursed */
    return;
  }
  if (cJSON_IsObject(v)) {
    size_t n = 0;
    for (const cJSON *c = v->child; c; c = c->next) n++;
    const cJSON **kids = malloc((n ? n : 1) * sizeof *kids);
    if (!kids) {
      b->oom = 1;
      return;
    }
    n = 0;
    for (const cJSON *c = v->child; c; c = c->next) kids[n++] = c;
    qsort(kids, n, sizeof *kids, cmp_key);
    put(b, "{", 1);
    for (size_t i = 0; i < n; i++) {
      if (i) put(b, ",", 1);
      put_string(b, kids[i]->string ? kids[i]->string : "");
      put(b, ":", 1);
      put_canon(b, kids[i], depth + 1);
    }
    put(b, "}", 1);
    free(kids);
  } else if (cJSON_IsArray(v)) {
    put(b, "[", 1);
    for (const cJSON *c = v->child; c; c = c->next) {
      if (c != v->child) put(b, ",", 1);
      put_canon(b, c, depth + 1);
    }
    put(b, "]", 1);
  } else if (cJSON_IsString(v)) put_string(b, v->valuestring ? v->valuestring : "");
  else if (cJSON_IsNumber(v)) put_number(b, v->valuedouble);
  else if (cJSON_IsTrue(v)) puts_(b, "true");
  else if (cJSON_IsFalse(v)) puts_(b, "false");
  else puts_(b, "null");
}

char *jobspec_params_canon(const cJSON *params)
{
  struct buf b = {0};
  if (!params) puts_(&b, "{}");
  else put_canon(&b, params, 0);
  if (b.oom) {
    free(b.p);
    return NULL;
  }
  return b.p;
}

/* ---- the whole spec ---- */

/* 1 if s holds the JSON escape \u0000: each backslash consumes the character after it, so an
 * escaped backslash followed by "u0000" is text, not the escape. */
static int has_nul_escape(const char *s)
{
  for (const char *p = s; *p; p++) {
    if (*p != '\\') continue;
    if ((p[1] == 'u' || p[1] == 'U') && !strncmp(p + 2, "0000", 4)) return 1;
    if (p[1]) p++;
  }
  return 0;
}

static int check_uid(const char *s)
{
  size_t n = strlen(s);
  if (n < 1 || n > JOBSPEC_UID_MAX || s[0] == '.' || s[n - 1] == '.') return -1;
  for (size_t i = 0; i < n; i++)
    if (!((s[i] >= '0' && s[i] <= '9') || s[i] == '.') || (s[i] == '.' && s[i + 1] == '.')) return -1;
  return 0;
}

/* An absolute directory path without "." or ".." components. */
static int check_dir(const cJSON *v, const char *path, char **out, char *err, size_t errlen)
{
  if (!cJSON_IsString(v) || !v->valuestring[0]) return bad(err, errlen, path, "must be a non-empty string");
  const char *s = v->valuestring;
  if (strlen(s) > PATH_MAXLEN) return bad(err, errlen, path, "longer than %d bytes", PATH_MAXLEN);
  if (s[0] != '/') return bad(err, errlen, path, "must be an absolute path");
  for (const char *c = s; *c;) {
    while (*c == '/') c++;
    const char *e = c;
    while (*e && *e != '/') e++;
    if ((e - c == 1 && c[0] == '.') || (e - c == 2 && c[0] == '.' && c[1] == '.'))
      return bad(err, errlen, path, "must not contain \".\" or \"..\" components");
    c = e;
  }
  if (!(*out = strdup(s))) return TP_ENOMEM;
  return 0;
}

/* A plain name inside a directory: not empty, no '/', not "." or "..". */
static int plain_name(const char *s)
{
  return s[0] && !strchr(s, '/') && strcmp(s, ".") && strcmp(s, "..") && strlen(s) <= NAME_MAXLEN;
}

static int get_int(const cJSON *root, const char *key, double lo, double hi, int required, double dflt,
                   double *out, char *err, size_t errlen)
{
  const cJSON *v = cJSON_GetObjectItemCaseSensitive(root, key);
  if (!v) {
    if (required) return bad(err, errlen, key, "required");
    *out = dflt;
    return 0;
  }
  if (num_in(v, lo, hi, 1, out)) return bad(err, errlen, key, "must be an integer in %.0f..%.0f", lo, hi);
  return 0;
}

int jobspec_parse(const char *text, struct jobspec *out, char *err, size_t errlen)
{
  static const char *const keys[] = {"version", "job_id",     "series_uid", "series_dir", "files",
                                     "profile", "params",     "output_dir", "stages",     "threads",
                                     "limits",  "parent_pid", NULL};
  static const char *const lkeys[] = {"memory_mb", "nice", "timeout_s", NULL};
  struct jobspec js;
  memset(&js, 0, sizeof js);
  memset(out, 0, sizeof *out);
  cJSON *root = NULL;
  const cJSON *v;
  double x;
  int rc = TP_EJOB;
  if (!text) {
    rc = bad(err, errlen, "spec", "no text");
    goto fail;
  }
  if (has_nul_escape(text)) {
    rc = bad(err, errlen, "spec", "a string holds \\u0000");
    goto fail;
  }
  root = cJSON_Parse(text);
  if (!root) {
    const char *at = cJSON_GetErrorPtr();
    rc = bad(err, errlen, "spec", "not JSON (near byte %ld)", at && at >= text ? (long)(at - text) : -1L);
    goto fail;
  }
  if (!cJSON_IsObject(root)) {
    rc = bad(err, errlen, "spec", "must be a JSON object");
    goto fail;
  }
  if ((rc = closed(root, keys, "", err, errlen))) goto fail;
  if ((rc = get_int(root, "version", 1, 1000, 1, 0, &x, err, errlen))) goto fail;
  if (x != JOBSPEC_VERSION) {
    rc = bad(err, errlen, "version", "must be %d (this worker's job spec version)", JOBSPEC_VERSION);
    goto fail;
  }
  if ((rc = get_int(root, "job_id", 1, JOB_ID_MAX, 1, 0, &x, err, errlen))) goto fail;
  js.job_id = (int64_t)x;
  v = cJSON_GetObjectItemCaseSensitive(root, "series_uid");
  if (!v) {
    rc = bad(err, errlen, "series_uid", "required");
    goto fail;
  }
  if (!cJSON_IsString(v) || check_uid(v->valuestring)) {
    rc = bad(err, errlen, "series_uid", "must be a DICOM UID (1-64 digits and dots, no empty component)");
    goto fail;
  }
  snprintf(js.series_uid, sizeof js.series_uid, "%s", v->valuestring);
  v = cJSON_GetObjectItemCaseSensitive(root, "series_dir");
  if (!v) {
    rc = bad(err, errlen, "series_dir", "required");
    goto fail;
  }
  if ((rc = check_dir(v, "series_dir", &js.series_dir, err, errlen))) goto fail;
  v = cJSON_GetObjectItemCaseSensitive(root, "files");
  if (!v) {
    rc = bad(err, errlen, "files", "required");
    goto fail;
  }
  int nf = cJSON_IsArray(v) ? cJSON_GetArraySize(v) : -1;
  if (nf < 1 || nf > FILES_MAX) {
    rc = bad(err, errlen, "files", "must be an array of 1..%d file names", FILES_MAX);
    goto fail;
  }
  if (!(js.files = calloc((size_t)nf, sizeof *js.files))) {
    rc = TP_ENOMEM;
    goto fail;
  }
  for (const cJSON *c = v->child; c; c = c->next) {
    char p[32];
    snprintf(p, sizeof p, "files[%zu]", js.nfiles);
    if (!cJSON_IsString(c) || !plain_name(c->valuestring)) {
      rc = bad(err, errlen, p, "must be a plain file name inside series_dir (not empty, no '/', not "
                               "\".\" or \"..\", at most %d bytes)", NAME_MAXLEN);
      goto fail;
    }
    if (!(js.files[js.nfiles++] = strdup(c->valuestring))) {
      rc = TP_ENOMEM;
      goto fail;
    }
  }
  v = cJSON_GetObjectItemCaseSensitive(root, "profile");
  if (!v) {
    rc = bad(err, errlen, "profile", "required");
    goto fail;
  }
  if (!cJSON_IsString(v) || !jobspec_profile_known(v->valuestring)) {
    rc = bad(err, errlen, "profile", "must be one of ct-bone, ct-organ, mr-brain, generic");
    goto fail;
  }
  snprintf(js.profile, sizeof js.profile, "%s", v->valuestring);
  v = cJSON_GetObjectItemCaseSensitive(root, "params");
  if ((rc = jobspec_check_params(js.profile, v, err, errlen))) {
    rc = TP_EJOB; /* the profile is known here: every refusal is a spec error */
    goto fail;
  }
  if (!(js.params = v ? cJSON_Duplicate(v, 1) : cJSON_CreateObject())) {
    rc = TP_ENOMEM;
    goto fail;
  }
  v = cJSON_GetObjectItemCaseSensitive(root, "output_dir");
  if (!v) {
    rc = bad(err, errlen, "output_dir", "required");
    goto fail;
  }
  if ((rc = check_dir(v, "output_dir", &js.output_dir, err, errlen))) goto fail;
  v = cJSON_GetObjectItemCaseSensitive(root, "stages");
  if (!v) {
    rc = bad(err, errlen, "stages", "required");
    goto fail;
  }
  if (!cJSON_IsArray(v) || !v->child) {
    rc = bad(err, errlen, "stages", "must be a non-empty array of \"mask\", \"mesh\"");
    goto fail;
  }
  for (const cJSON *c = v->child; c; c = c->next) {
    int bit = !cJSON_IsString(c)                ? 0
              : !strcmp(c->valuestring, "mask") ? JOBSPEC_STAGE_MASK
              : !strcmp(c->valuestring, "mesh") ? JOBSPEC_STAGE_MESH
                                                : 0;
    if (!bit || (js.stages & bit)) {
      rc = bad(err, errlen, "stages", bit ? "a stage is named twice" : "must hold only \"mask\" and \"mesh\"");
      goto fail;
    }
    js.stages |= bit;
  }
  if ((js.stages & JOBSPEC_STAGE_MESH) && !(js.stages & JOBSPEC_STAGE_MASK)) {
    rc = bad(err, errlen, "stages", "\"mesh\" requires \"mask\"");
    goto fail;
  }
  if ((rc = get_int(root, "threads", 1, 256, 0, 1, &x, err, errlen))) goto fail;
  js.threads = (int)x;
  if ((rc = get_int(root, "parent_pid", 1, 4194304, 0, 0, &x, err, errlen))) goto fail;
  js.parent_pid = (long)x;
  v = cJSON_GetObjectItemCaseSensitive(root, "limits");
  if (v) {
    if (!cJSON_IsObject(v)) {
      rc = bad(err, errlen, "limits", "must be an object");
      goto fail;
    }
    if ((rc = closed(v, lkeys, "limits", err, errlen))) goto fail;
    if ((rc = get_int(v, "memory_mb", 0, 16777216, 0, 0, &x, err, errlen))) goto lfail;
    js.memory_mb = (long)x;
    if ((rc = get_int(v, "nice", 0, 19, 0, 0, &x, err, errlen))) goto lfail;
    js.nice = (int)x;
    if ((rc = get_int(v, "timeout_s", 0, 604800, 0, 0, &x, err, errlen))) goto lfail;
    js.timeout_s = (int)x;
  }
  cJSON_Delete(root);
  *out = js;
  return 0;
lfail:
  if (err && errlen) { /* get_int named the key alone: put it under limits */
    char t[512];
    snprintf(t, sizeof t, "limits.%s", err);
    snprintf(err, errlen, "%s", t);
  }
fail:
  cJSON_Delete(root);
  jobspec_free(&js);
  return rc;
}

char *jobspec_write(const struct jobspec *js)
{
  char *txt = NULL, idtxt[24];
  cJSON *o = cJSON_CreateObject(), *a, *l;
  snprintf(idtxt, sizeof idtxt, "%lld", (long long)js->job_id); /* exact (cJSON's printer is not) */
  if (!o) return NULL;
  if (!cJSON_AddNumberToObject(o, "version", JOBSPEC_VERSION) ||
      !cJSON_AddRawToObject(o, "job_id", idtxt) ||
      !cJSON_AddStringToObject(o, "series_uid", js->series_uid) ||
      !cJSON_AddStringToObject(o, "series_dir", js->series_dir ? js->series_dir : "") ||
      !(a = cJSON_AddArrayToObject(o, "files")))
    goto fail;
  for (size_t i = 0; i < js->nfiles; i++) {
    cJSON *s = cJSON_CreateString(js->files[i]);
    if (!s) goto fail;
    cJSON_AddItemToArray(a, s);
  }
  cJSON *p = js->params ? cJSON_Duplicate(js->params, 1) : cJSON_CreateObject();
  if (!cJSON_AddStringToObject(o, "profile", js->profile) || !p) {
    cJSON_Delete(p);
    goto fail;
  }
  cJSON_AddItemToObject(o, "params", p);
  if (!cJSON_AddStringToObject(o, "output_dir", js->output_dir ? js->output_dir : "") ||
      !(a = cJSON_AddArrayToObject(o, "stages")))
    goto fail;
  if (js->stages & JOBSPEC_STAGE_MASK) cJSON_AddItemToArray(a, cJSON_CreateString("mask"));
  if (js->stages & JOBSPEC_STAGE_MESH) cJSON_AddItemToArray(a, cJSON_CreateString("mesh"));
  if (!cJSON_AddNumberToObject(o, "threads", js->threads) || !(l = cJSON_AddObjectToObject(o, "limits")) ||
      !cJSON_AddNumberToObject(l, "memory_mb", (double)js->memory_mb) ||
      !cJSON_AddNumberToObject(l, "nice", js->nice) || !cJSON_AddNumberToObject(l, "timeout_s", js->timeout_s))
    goto fail;
  if (js->parent_pid > 0 && !cJSON_AddNumberToObject(o, "parent_pid", (double)js->parent_pid)) goto fail;
  txt = cJSON_PrintUnformatted(o);
fail:
  cJSON_Delete(o);
  return txt;
}

void jobspec_free(struct jobspec *js)
{
  if (!js) return;
  for (size_t i = 0; js->files && i < js->nfiles; i++) free(js->files[i]);
  free(js->files);
  free(js->series_dir);
  free(js->output_dir);
  cJSON_Delete(js->params);
  memset(js, 0, sizeof *js);
}
