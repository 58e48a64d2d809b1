/* auth: the REST API's bearer tokens (issue 15). A token is 32 random bytes (getrandom) printed
 * once as "tp_" + base64url (46 characters); the index keeps only its SHA-256 (hex) in the table
 * tokens of schema.sql, with a name, a role (read: GET; admin: every method) and its revocation.
 *
 * Two halves. The administration (auth_token_create / _list / _revoke) works on the index file
 * by path, from `tetrapacsd token ...` (main.c), also while a server runs on it. The per-request
 * check (struct auth, auth_check) never queries SQLite: it hashes the presented token and looks
 * the hash up in an in-memory copy of the valid tokens, compared with CRYPTO_memcmp. A thread of
 * its own refreshes that copy when the database changed (PRAGMA data_version, looked at every
 * refresh_ms), so that a revoked token is refused at most refresh_ms (1 s in the server) plus
 * one reload after the revocation commits; the same thread writes last_used_at in batches
 * (every AUTH_LAST_USED_S and at auth_close), never on the request path. */
#ifndef AUTH_H
#define AUTH_H

#include <stddef.h>
#include <stdint.h>

enum auth_role { AUTH_ROLE_NONE = 0, AUTH_ROLE_READ = 1, AUTH_ROLE_ADMIN = 2 };

/* What the check says of one request. */
enum auth_verdict {
  AUTH_OK = 0,         /* a valid token of a sufficient role (or none needed) */
  AUTH_MISSING = 1,    /* no Authorization header: 401 */
  AUTH_INVALID = 2,    /* a malformed header, or an unknown or revoked token: 401 */
  AUTH_FORBIDDEN = 3,  /* a valid token whose role is too low: 403 */
};

#define AUTH_TOKEN_LEN 46        /* "tp_" + 43 base64url characters of 32 bytes */
#define AUTH_HEADER_MAX 512      /* a longer Authorization header is refused unparsed */
#define AUTH_NAME_MAX 64         /* a token's name: 1..63 characters [A-Za-z0-9._-], not all digits */
#define AUTH_MAX_TOKENS 4096     /* valid tokens the check holds (more: the newest are left out, warned) */
#define AUTH_LAST_USED_S 60      /* last_used_at is written at most this late */

/* ---- pure helpers (unit-tested) ---- */

/* SHA-256 of len bytes as 64 lower-case hex digits and a NUL. */
void auth_hash_hex(const char *token, size_t len, char out[65]);
/* The token of an Authorization header value: "Bearer" (any case), one or more spaces, a
 * token68 (RFC 7235: [A-Za-z0-9._~+/-]+ then '='*), optional trailing spaces. 0 with
 * [*tok, *tok + *len) inside header, or TP_EINVAL (NULL, over AUTH_HEADER_MAX, another scheme,
 * no token, a character outside token68). */
int auth_bearer_parse(const char *header, const char **tok, size_t *len);
/* "read" | "admin" -> role; AUTH_ROLE_NONE otherwise. */
enum auth_role auth_role_parse(const char *s);
const char *auth_role_name(enum auth_role r);   /* "read" | "admin" | "none" */
/* 1 if s is a usable token name (see AUTH_NAME_MAX). */
int auth_name_ok(const char *s);

/* ---- administration, on the index file (its schema applied by idx_sqlite_open first) ---- */

struct auth_token {
  int64_t id;
  char name[AUTH_NAME_MAX];
  enum auth_role role;
  double created_at, revoked_at, last_used_at;  /* Unix s; 0 = never */
};

/* Creates a token: secret (AUTH_TOKEN_LEN + 1 bytes, the caller's) gets the text to show once;
 * only its hash is stored. name NULL or "": "token-<id>". *out describes the new row.
 * TP_EINVAL (bad role or name), TP_EEXIST (the name is taken, revoked tokens' names included),
 * TP_EDB, TP_EIO (no randomness); detail in err. */
int auth_token_create(const char *db_path, enum auth_role role, const char *name,
                      char secret[AUTH_TOKEN_LEN + 1], struct auth_token *out, char *err, size_t errlen);
/* Calls cb for every token (revoked ones too), by id; a non-zero return of cb stops the walk
 * and is returned. */
int auth_token_list(const char *db_path, int (*cb)(void *arg, const struct auth_token *t), void *arg,
                    char *err, size_t errlen);
/* Revokes the token named which, or of id which when it is all digits. 0 and *out (the row
 * after; *was_revoked 1 if it already was, its revocation time kept), TP_ENOENT, TP_EDB. */
int auth_token_revoke(const char *db_path, const char *which, struct auth_token *out, int *was_revoked,
                      char *err, size_t errlen);

/* ---- the per-request check ---- */

struct auth;

/* Loads the valid tokens of db_path and starts the refresh thread (every refresh_ms, at least
 * 10). *out is freed with auth_close. TP_EDB with detail in err. */
int auth_open(const char *db_path, int refresh_ms, struct auth **out, char *err, size_t errlen);
/* Writes the pending last_used_at, stops the thread, frees a. NULL is a no-op. */
void auth_close(struct auth *a);
/* Judges an Authorization header value (NULL: absent) against the role a route needs
 * (AUTH_ROLE_NONE: nothing needed, always AUTH_OK). On AUTH_OK and AUTH_FORBIDDEN with a valid
 * token, name gets its name (else ""). Safe from any thread; no SQLite, no allocation. */
enum auth_verdict auth_check(struct auth *a, const char *authorization, enum auth_role need, char *name,
                             size_t namelen);
/* Reloads now (tests; the thread does it by itself). 0 or TP_EDB. */
int auth_refresh(struct auth *a);

#endif
