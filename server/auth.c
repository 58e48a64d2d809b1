/* auth: bearer tokens, their administration and the per-request check (see auth.h).
 *
 * DESIGN. The check holds a snapshot of the valid tokens (id, role, name, the 32 bytes of the
 * SHA-256) behind a read-write lock: request threads take the read lock, hash the presented
 * token with SHA-256 and compare it with each entry by CRYPTO_memcmp. Only the hash of the
 * presented token is compared, so neither the comparison nor the lookup depends on the secret
 * bytes an attacker tries. The refresh thread owns two SQLite connections of its own: a reader,
 * on which `PRAGMA data_version` tells whether any other connection (the server's or a `tetrapacsd
 * token` process) committed since the last look, and then a new snapshot is read and swapped in
 * under the write lock; and a writer, opened at the first need, for last_used_at. A request
 * marks its entry's used_at (an atomic store, no lock beyond the read lock); the thread collects
 * the marks and writes them in one transaction every AUTH_LAST_USED_S. */
#include "auth.h"

#include "log.h"
#include "tp_err.h"

#include <errno.h>
#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/sha.h>
#include <pthread.h>
#include <sqlite3.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/random.h>
#include <sys/time.h>
#include <time.h>

#define TOKEN_PREFIX "tp_"
#define TOKEN_BYTES 32

/* ---- pure helpers ---- */

void auth_hash_hex(const char *token, size_t len, char out[65])
{
  static const char hex[] = "0123456789abcdef";
  unsigned char d[SHA256_DIGEST_LENGTH];
  SHA256((const unsigned char *)token, len, d);
  for (int i = 0; i < SHA256_DIGEST_LENGTH; i++) {
    out[2 * i] = hex[d[i] >> 4];
    out[2 * i + 1] = hex[d[i] & 15];
  }
  out[64] = 0;
}

static int token68_char(char c)
{
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-' || c == '.' ||
         c == '_' || c == '~' || c == '+' || c == '/';
}

int auth_bearer_parse(const char *h, const char **tok, size_t *len)
{
  if (!h) return TP_EINVAL;
  size_t n = strnlen(h, AUTH_HEADER_MAX + 1);
  if (n > AUTH_HEADER_MAX) return TP_EINVAL;
  while (*h == ' ' || *h == '\t') h++;
  if (strncasecmp(h, "Bearer", 6) != 0 || (h[6] != ' ' && h[6] != '\t')) return TP_EINVAL;
  const char *s = h + 6;
  while (*s == ' ' || *s == '\t') s++;
  const char *t = s;
  while (token68_char(*s)) s++;
  if (s == t) return TP_EINVAL;  /* no token, or one starting with '=' */
  while (*s == '=') s++;
  size_t tl = (size_t)(s - t);
  while (*s == ' ' || *s == '\t') s++;
  if (*s) return TP_EINVAL;      /* a second word, a comma, a control character... */
  *tok = t;
  *len = tl;
  return 0;
}

enum auth_role auth_role_parse(const char *s)
{
  if (s && strcmp(s, "read") == 0) return AUTH_ROLE_READ;
  if (s && strcmp(s, "admin") == 0) return AUTH_ROLE_ADMIN;
  return AUTH_ROLE_NONE;
}

const char *auth_role_name(enum auth_role r)
{
  return r == AUTH_ROLE_READ ? "read" : r == AUTH_ROLE_ADMIN ? "admin" : "none";
}

int auth_name_ok(const char *s)
{
  size_t n = s ? strlen(s) : 0;
  if (n == 0 || n >= AUTH_NAME_MAX) return 0;
  int digits_only = 1;
  for (const char *p = s; *p; p++) {
    char c = *p;
    if (!((c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' || c == '_' ||
          c == '-'))
      return 0;
    if (c < '0' || c > '9') digits_only = 0;
  }
  return !digits_only;  /* all digits would read as an id in `token revoke` */
}

static int from_hex(const char *s, unsigned char out[TOKEN_BYTES])
{
  if (strlen(s) != 2 * TOKEN_BYTES) return -1;
  for (int i = 0; i < TOKEN_BYTES; i++) {
    int v = 0;
    for (int k = 0; k < 2; k++) {
      char c = s[2 * i + k];
      int d = c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : -1;
      if (d < 0) return -1;
      v = v * 16 + d;
    }
    out[i] = (unsigned char)v;
  }
  return 0;
}

static double now_s(void)
{
  struct timeval tv;
  gettimeofday(&tv, NULL);
  return (double)tv.tv_sec + tv.tv_usec / 1e6;
}

/* ---- the database ---- */

static int dberr(sqlite3 *db, const char *what, char *err, size_t errlen)
{
  if (err) snprintf(err, errlen, "%s: %s", what, db ? sqlite3_errmsg(db) : "cannot open");
  return TP_EDB;
}

/* Opens the existing index file (never creates one) with the server's busy timeout. */
static int open_db(const char *path, sqlite3 **db, char *err, size_t errlen)
{
  *db = NULL;
  if (sqlite3_open_v2(path, db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX, NULL) != SQLITE_OK) {
    int rc = dberr(*db, path, err, errlen);
    sqlite3_close(*db);
    *db = NULL;
    return rc;
  }
  sqlite3_busy_timeout(*db, 10000);
  sqlite3_stmt *st = NULL;
  if (sqlite3_prepare_v2(*db, "SELECT count(*) FROM tokens", -1, &st, NULL) != SQLITE_OK ||
      sqlite3_step(st) != SQLITE_ROW) {
    if (err) snprintf(err, errlen, "%s: no tokens table (schema older than version 5?)", path);
    sqlite3_finalize(st);
    sqlite3_close(*db);
    *db = NULL;
    return TP_EDB;
  }
  sqlite3_finalize(st);
  return 0;
}

static const char *col(sqlite3_stmt *st, int i)
{
  const char *s = (const char *)sqlite3_column_text(st, i);
  return s ? s : "";
}

#define TOKEN_COLS "id, name, role, created_at, coalesce(revoked_at, 0), coalesce(last_used_at, 0)"

static void row_token(sqlite3_stmt *st, struct auth_token *t)
{
  memset(t, 0, sizeof *t);
  t->id = sqlite3_column_int64(st, 0);
  snprintf(t->name, sizeof t->name, "%s", col(st, 1));
  t->role = auth_role_parse(col(st, 2));
  t->created_at = sqlite3_column_double(st, 3);
  t->revoked_at = sqlite3_column_double(st, 4);
  t->last_used_at = sqlite3_column_double(st, 5);
}

/* 32 random bytes as "tp_" + base64url without padding. */
static int new_secret(char out[AUTH_TOKEN_LEN + 1], char *err, size_t errlen)
{
  unsigned char raw[TOKEN_BYTES];
  size_t got = 0;
  while (got < sizeof raw) {
    ssize_t n = getrandom(raw + got, sizeof raw - got, 0);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      snprintf(err, errlen, "getrandom: %s", strerror(errno));
      return TP_EIO;
    }
    got += (size_t)n;
  }
  unsigned char b64[4 * ((TOKEN_BYTES + 2) / 3) + 1];
  int n = EVP_EncodeBlock(b64, raw, sizeof raw);
  OPENSSL_cleanse(raw, sizeof raw);
  char *o = out + strlen(TOKEN_PREFIX);
  memcpy(out, TOKEN_PREFIX, strlen(TOKEN_PREFIX));
  for (int i = 0; i < n && b64[i] != '='; i++) *o++ = b64[i] == '+' ? '-' : b64[i] == '/' ? '_' : (char)b64[i];
  *o = 0;
  return (size_t)(o - out) == AUTH_TOKEN_LEN ? 0 : TP_EINTERNAL;
}

int auth_token_create(const char *db_path, enum auth_role role, const char *name,
                      char secret[AUTH_TOKEN_LEN + 1], struct auth_token *out, char *err, size_t errlen)
{
  sqlite3 *db = NULL;
  sqlite3_stmt *st = NULL;
  char hash[65], nm[AUTH_NAME_MAX];
  int rc;
  secret[0] = 0;
  if (role != AUTH_ROLE_READ && role != AUTH_ROLE_ADMIN) {
    snprintf(err, errlen, "the role must be read or admin");
    return TP_EINVAL;
  }
  if (name && name[0] && !auth_name_ok(name)) {
    snprintf(err, errlen, "bad token name \"%s\" (1 to %d characters of A-Z a-z 0-9 . _ -, not only digits)", name,
             AUTH_NAME_MAX - 1);
    return TP_EINVAL;
  }
  if ((rc = new_secret(secret, err, errlen))) return rc;
  auth_hash_hex(secret, strlen(secret), hash);
  if ((rc = open_db(db_path, &db, err, errlen))) goto fail;
  if (sqlite3_exec(db, "BEGIN IMMEDIATE", NULL, NULL, NULL) != SQLITE_OK) { rc = dberr(db, "begin", err, errlen); goto fail; }
  if (name && name[0]) {
    snprintf(nm, sizeof nm, "%s", name);
  } else {
    if (sqlite3_prepare_v2(db, "SELECT coalesce(max(id), 0) + 1 FROM tokens", -1, &st, NULL) != SQLITE_OK ||
        sqlite3_step(st) != SQLITE_ROW) { rc = dberr(db, "next id", err, errlen); goto fail_tx; }
    snprintf(nm, sizeof nm, "token-%lld", (long long)sqlite3_column_int64(st, 0));
    sqlite3_finalize(st);
    st = NULL;
  }
  if (sqlite3_prepare_v2(db, "SELECT count(*) FROM tokens WHERE name = ?1", -1, &st, NULL) != SQLITE_OK) {
    rc = dberr(db, "name check", err, errlen);
    goto fail_tx;
  }
  sqlite3_bind_text(st, 1, nm, -1, SQLITE_STATIC);
  if (sqlite3_step(st) != SQLITE_ROW) { rc = dberr(db, "name check", err, errlen); goto fail_tx; }
  if (sqlite3_column_int64(st, 0) > 0) {
    snprintf(err, errlen, "a token named \"%s\" exists (names are never reused, revoked tokens' included)", nm);
    rc = TP_EEXIST;
    goto fail_tx;
  }
  sqlite3_finalize(st);
  st = NULL;
  double now = now_s();
  if (sqlite3_prepare_v2(db, "INSERT INTO tokens(name, role, hash, created_at) VALUES(?1, ?2, ?3, ?4)", -1, &st,
                         NULL) != SQLITE_OK) { rc = dberr(db, "insert", err, errlen); goto fail_tx; }
  sqlite3_bind_text(st, 1, nm, -1, SQLITE_STATIC);
  sqlite3_bind_text(st, 2, auth_role_name(role), -1, SQLITE_STATIC);
  sqlite3_bind_text(st, 3, hash, -1, SQLITE_STATIC);
  sqlite3_bind_double(st, 4, now);
  if (sqlite3_step(st) != SQLITE_DONE) { rc = dberr(db, "insert", err, errlen); goto fail_tx; }
  sqlite3_finalize(st);
  st = NULL;
  int64_t id = sqlite3_last_insert_rowid(db);
  if (sqlite3_exec(db, "COMMIT", NULL, NULL, NULL) != SQLITE_OK) { rc = dberr(db, "commit", err, errlen); goto fail_tx; }
  sqlite3_close(db);
  memset(out, 0, sizeof *out);
  out->id = id;
  snprintf(out->name, sizeof out->name, "%s", nm);
  out->role = role;
  out->created_at = now;
  return 0;
fail_tx:
  sqlite3_finalize(st);
  st = NULL;
  sqlite3_exec(db, "ROLLBACK", NULL, NULL, NULL);
fail:
  sqlite3_finalize(st);
  sqlite3_close(db);
  OPENSSL_cleanse(secret, AUTH_TOKEN_LEN + 1);
  secret[0] = 0;
  return rc;
}

int auth_token_list(const char *db_path, int (*cb)(void *arg, const struct auth_token *t), void *arg, char *err,
                    size_t errlen)
{
  sqlite3 *db = NULL;
  sqlite3_stmt *st = NULL;
  int rc = open_db(db_path, &db, err, errlen);
  if (rc) return rc;
  if (sqlite3_prepare_v2(db, "SELECT " TOKEN_COLS " FROM tokens ORDER BY id", -1, &st, NULL) != SQLITE_OK) {
    rc = dberr(db, "list", err, errlen);
    goto out;
  }
  int s;
  while ((s = sqlite3_step(st)) == SQLITE_ROW) {
    struct auth_token t;
    row_token(st, &t);
    if ((rc = cb(arg, &t))) goto out;
  }
  if (s != SQLITE_DONE) rc = dberr(db, "list", err, errlen);
out:
  sqlite3_finalize(st);
  sqlite3_close(db);
  return rc;
}

int auth_token_revoke(const char *db_path, const char *which, struct auth_token *out, int *was_revoked, char *err,
                      size_t errlen)
{
  sqlite3 *db = NULL;
  sqlite3_stmt *st = NULL;
  *was_revoked = 0;
  int by_id = which[0] != 0 && strspn(which, "0123456789") == strlen(which) && strlen(which) <= 18;
  int rc = open_db(db_path, &db, err, errlen);
  if (rc) return rc;
  if (sqlite3_exec(db, "BEGIN IMMEDIATE", NULL, NULL, NULL) != SQLITE_OK) { rc = dberr(db, "begin", err, errlen); goto out; }
  if (sqlite3_prepare_v2(db, by_id ? "SELECT " TOKEN_COLS " FROM tokens WHERE id = ?1"
                                   : "SELECT " TOKEN_COLS " FROM tokens WHERE name = ?1",
                         -1, &st, NULL) != SQLITE_OK) { rc = dberr(db, "revoke", err, errlen); goto out; }
  if (by_id) sqlite3_bind_int64(st, 1, strtoll(which, NULL, 10));
  else sqlite3_bind_text(st, 1, which, -1, SQLITE_STATIC);
  int s = sqlite3_step(st);
  if (s == SQLITE_DONE) {
    snprintf(err, errlen, "no token %s \"%s\" (see token list)", by_id ? "with id" : "named", which);
    rc = TP_ENOENT;
    goto out;
  }
  if (s != SQLITE_ROW) { rc = dberr(db, "revoke", err, errlen); goto out; }
  row_token(st, out);
  sqlite3_finalize(st);
  st = NULL;
  if (out->revoked_at > 0) {
    *was_revoked = 1;
  } else {
    double now = now_s();
    if (sqlite3_prepare_v2(db, "UPDATE tokens SET revoked_at = ?2 WHERE id = ?1", -1, &st, NULL) != SQLITE_OK) {
      rc = dberr(db, "revoke", err, errlen);
      goto out;
    }
    sqlite3_bind_int64(st, 1, out->id);
    sqlite3_bind_double(st, 2, now);
    if (sqlite3_step(st) != SQLITE_DONE) { rc = dberr(db, "revoke", err, errlen); goto out; }
    out->revoked_at = now;
  }
  if (sqlite3_exec(db, "COMMIT", NULL, NULL, NULL) != SQLITE_OK) rc = dberr(db, "commit", err, errlen);
out:
  sqlite3_finalize(st);
  if (rc) sqlite3_exec(db, "ROLLBACK", NULL, NULL, NULL);
  sqlite3_close(db);
  return rc;
}

/* ---- the check ---- */

struct entry {
  int64_t id;
  unsigned char digest[TOKEN_BYTES];  /* SHA-256 of the token */
  enum auth_role role;
  char name[AUTH_NAME_MAX];
  _Atomic int64_t used_at;            /* Unix s of the last use not yet written, 0: none */
};

struct snap {
  size_t n;
  struct entry e[];
};

struct used { int64_t id, at; };

struct auth {
  char path[4096];
  int refresh_ms;
  pthread_rwlock_t lk;       /* guards cur (requests read, the refresh swaps) */
  struct snap *cur;
  pthread_mutex_t rmu;       /* one reload at a time; guards r, w, version, pend */
  sqlite3 *r, *w;            /* reader (data_version, snapshots), writer (last_used_at; lazily) */
  int64_t version;           /* data_version of the loaded snapshot */
  struct used *pend;         /* marks taken from swapped-out snapshots, not yet written */
  size_t npend, cappend;
  pthread_t thread;
  pthread_mutex_t mu;        /* guards stop; with cv the thread's sleep */
  pthread_cond_t cv;
  int stop;
};

static int64_t data_version(sqlite3 *db)
{
  sqlite3_stmt *st = NULL;
  int64_t v = -1;
  if (sqlite3_prepare_v2(db, "PRAGMA data_version", -1, &st, NULL) == SQLITE_OK && sqlite3_step(st) == SQLITE_ROW)
    v = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  return v;
}

static void pend_add(struct auth *a, int64_t id, int64_t at)
{
  for (size_t i = 0; i < a->npend; i++)
    if (a->pend[i].id == id) {
      if (at > a->pend[i].at) a->pend[i].at = at;
      return;
    }
  if (a->npend == a->cappend) {
    size_t cap = a->cappend ? 2 * a->cappend : 16;
    struct used *v = realloc(a->pend, cap * sizeof *v);
    if (!v) return;  /* a lost mark: last_used_at only */
    a->pend = v;
    a->cappend = cap;
  }
  a->pend[a->npend++] = (struct used){id, at};
}

/* Moves the used marks of s into a->pend (rmu held). */
static void take_marks(struct auth *a, struct snap *s)
{
  for (size_t i = 0; s && i < s->n; i++) {
    int64_t at = atomic_exchange_explicit(&s->e[i].used_at, 0, memory_order_relaxed);
    if (at) pend_add(a, s->e[i].id, at);
  }
}

/* Reads the valid tokens into a new snapshot and swaps it in (rmu held). */
static int reload(struct auth *a, char *err, size_t errlen)
{
  sqlite3_stmt *st = NULL;
  struct snap *s = NULL;
  size_t cap = 16;
  int64_t v = data_version(a->r);  /* before the read: a commit in between reloads again next time */
  if (sqlite3_prepare_v2(a->r, "SELECT id, name, role, hash FROM tokens WHERE revoked_at IS NULL ORDER BY id", -1,
                         &st, NULL) != SQLITE_OK)
    return dberr(a->r, "tokens", err, errlen);
  s = malloc(sizeof *s + cap * sizeof s->e[0]);
  if (!s) { sqlite3_finalize(st); return TP_ENOMEM; }
  s->n = 0;
  int rc, skipped = 0;
  while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
    if (s->n == AUTH_MAX_TOKENS) { skipped++; continue; }
    if (s->n == cap) {
      cap *= 2;
      struct snap *b = realloc(s, sizeof *s + cap * sizeof s->e[0]);
      if (!b) { free(s); sqlite3_finalize(st); return TP_ENOMEM; }
      s = b;
    }
    struct entry *e = &s->e[s->n];
    memset(e, 0, sizeof *e);
    e->id = sqlite3_column_int64(st, 0);
    snprintf(e->name, sizeof e->name, "%s", col(st, 1));
    e->role = auth_role_parse(col(st, 2));
    if (e->role == AUTH_ROLE_NONE || from_hex(col(st, 3), e->digest) != 0) {
      log_warn("http", "token row ignored (bad role or hash) id=%lld", (long long)e->id);
      continue;
    }
    atomic_init(&e->used_at, 0);
    s->n++;
  }
  sqlite3_finalize(st);
  if (rc != SQLITE_DONE) { free(s); return dberr(a->r, "tokens", err, errlen); }
  if (skipped) log_warn("http", "more valid tokens than the check holds held=%d left_out=%d", AUTH_MAX_TOKENS, skipped);
  pthread_rwlock_wrlock(&a->lk);
  struct snap *old = a->cur;
  a->cur = s;
  pthread_rwlock_unlock(&a->lk);
  take_marks(a, old);  /* no request holds old any more */
  free(old);
  a->version = v;
  return 0;
}

/* Writes the used marks as last_used_at in one transaction (rmu held). A failure is logged and
 * the marks dropped: they are only a hint for the administrator. */
static void flush_used(struct auth *a)
{
  pthread_rwlock_rdlock(&a->lk);
  take_marks(a, a->cur);
  pthread_rwlock_unlock(&a->lk);
  if (!a->npend) return;
  char err[256] = "";
  if (!a->w && open_db(a->path, &a->w, err, sizeof err) != 0) {
    log_warn("http", "cannot write tokens' last use error=\"%s\"", err);
    a->npend = 0;
    return;
  }
  sqlite3_stmt *st = NULL;
  int ok = sqlite3_exec(a->w, "BEGIN IMMEDIATE", NULL, NULL, NULL) == SQLITE_OK &&
           sqlite3_prepare_v2(a->w, "UPDATE tokens SET last_used_at = max(coalesce(last_used_at, 0), ?2) WHERE id = ?1",
                              -1, &st, NULL) == SQLITE_OK;
  for (size_t i = 0; ok && i < a->npend; i++) {
    sqlite3_bind_int64(st, 1, a->pend[i].id);
    sqlite3_bind_double(st, 2, (double)a->pend[i].at);
    ok = sqlite3_step(st) == SQLITE_DONE;
    sqlite3_reset(st);
  }
  sqlite3_finalize(st);
  if (ok) ok = sqlite3_exec(a->w, "COMMIT", NULL, NULL, NULL) == SQLITE_OK;
  if (!ok) {
    log_warn("http", "cannot write tokens' last use error=\"%s\"", sqlite3_errmsg(a->w));
    sqlite3_exec(a->w, "ROLLBACK", NULL, NULL, NULL);
  }
  a->npend = 0;
}

int auth_refresh(struct auth *a)
{
  char err[256];
  pthread_mutex_lock(&a->rmu);
  int rc = reload(a, err, sizeof err);
  pthread_mutex_unlock(&a->rmu);
  return rc;
}

static void *refresher(void *arg)
{
  struct auth *a = arg;
  double last_flush = now_s();
  pthread_mutex_lock(&a->mu);
  while (!a->stop) {
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    long ns = ts.tv_nsec + (long)(a->refresh_ms % 1000) * 1000000L;
    ts.tv_sec += a->refresh_ms / 1000 + ns / 1000000000L;
    ts.tv_nsec = ns % 1000000000L;
    while (!a->stop && pthread_cond_timedwait(&a->cv, &a->mu, &ts) != ETIMEDOUT) {}
    if (a->stop) break;
    pthread_mutex_unlock(&a->mu);
    pthread_mutex_lock(&a->rmu);
    int64_t v = data_version(a->r);
    if (v != a->version) {
      char err[256];
      int rc = reload(a, err, sizeof err);
      if (rc) log_warn("http", "token reload failed, the previous tokens stay error=\"%s\"", err);
    }
    if (now_s() - last_flush >= AUTH_LAST_USED_S) {
      flush_used(a);
      last_flush = now_s();
    }
    pthread_mutex_unlock(&a->rmu);
    pthread_mutex_lock(&a->mu);
  }
  pthread_mutex_unlock(&a->mu);
  return NULL;
}

int auth_open(const char *db_path, int refresh_ms, struct auth **out, char *err, size_t errlen)
{
  *out = NULL;
  struct auth *a = calloc(1, sizeof *a);
  if (!a) return TP_ENOMEM;
  int rc = 0;
  snprintf(a->path, sizeof a->path, "%s", db_path);
  a->refresh_ms = refresh_ms < 10 ? 10 : refresh_ms;
  pthread_rwlock_init(&a->lk, NULL);
  pthread_mutex_init(&a->rmu, NULL);
  pthread_mutex_init(&a->mu, NULL);
  pthread_cond_init(&a->cv, NULL);
  if ((rc = open_db(db_path, &a->r, err, errlen))) goto fail;
  if ((rc = reload(a, err, errlen))) goto fail;
  if (pthread_create(&a->thread, NULL, refresher, a) != 0) {
    snprintf(err, errlen, "cannot start the token refresh thread");
    rc = TP_EINTERNAL;
    goto fail;
  }
  *out = a;
  return 0;
fail:
  sqlite3_close(a->r);
  free(a->cur);
  pthread_cond_destroy(&a->cv);
  pthread_mutex_destroy(&a->mu);
  pthread_mutex_destroy(&a->rmu);
  pthread_rwlock_destroy(&a->lk);
  free(a);
  return rc;
}

void auth_close(struct auth *a)
{
  if (!a) return;
  pthread_mutex_lock(&a->mu);
  a->stop = 1;
  pthread_cond_signal(&a->cv);
  pthread_mutex_unlock(&a->mu);
  pthread_join(a->thread, NULL);
  pthread_mutex_lock(&a->rmu);
  flush_used(a);
  pthread_mutex_unlock(&a->rmu);
  sqlite3_close(a->w);
  sqlite3_close(a->r);
  free(a->cur);
  free(a->pend);
  pthread_cond_destroy(&a->cv);
  pthread_mutex_destroy(&a->mu);
  pthread_mutex_destroy(&a->rmu);
  pthread_rwlock_destroy(&a->lk);
  free(a);
}

enum auth_verdict auth_check(struct auth *a, const char *authorization, enum auth_role need, char *name,
                             size_t namelen)
{
  if (name && namelen) name[0] = 0;
  if (need == AUTH_ROLE_NONE) return AUTH_OK;
  if (!authorization) return AUTH_MISSING;
  const char *tok;
  size_t len;
  if (auth_bearer_parse(authorization, &tok, &len) != 0) return AUTH_INVALID;
  unsigned char d[SHA256_DIGEST_LENGTH];
  SHA256((const unsigned char *)tok, len, d);
  enum auth_role role = AUTH_ROLE_NONE;
  pthread_rwlock_rdlock(&a->lk);
  const struct snap *s = a->cur;
  for (size_t i = 0; s && i < s->n; i++) {
    struct entry *e = (struct entry *)&s->e[i];
    if (CRYPTO_memcmp(d, e->digest, sizeof d) != 0) continue;
    role = e->role;
    if (name && namelen) snprintf(name, namelen, "%s", e->name);
    int64_t t = (int64_t)time(NULL);
    if (atomic_load_explicit(&e->used_at, memory_order_relaxed) != t)
      atomic_store_explicit(&e->used_at, t, memory_order_relaxed);
    break;
  }
  pthread_rwlock_unlock(&a->lk);
  if (role == AUTH_ROLE_NONE) return AUTH_INVALID;
  return role >= need ? AUTH_OK : AUTH_FORBIDDEN;
}
