/* tetrapacsd: parses the configuration and runs the engine (srv.c); or, with a first argument
 * "token", administers the REST API's bearer tokens (auth.h) in the index of the configured
 * data directory and exits, also while a server runs on it. */
#include "auth.h"
#include "cfg.h"
#include "idx_sqlite.h"
#include "log.h"
#include "srv.h"
#include "tp_err.h"

#include <stdio.h>
#include <string.h>
#include <time.h>

static const char token_usage[] =
  "usage: tetrapacsd token create --role read|admin [--name NAME] [--config FILE] [--data-dir DIR]\n"
  "       tetrapacsd token list [--config FILE] [--data-dir DIR]\n"
  "       tetrapacsd token revoke NAME|ID [--config FILE] [--data-dir DIR]\n"
  "create prints the new token once on stdout (only its SHA-256 is stored); list never shows\n"
  "secrets; revoke refuses the token within about a second, also on a running server. Any other\n"
  "flag of tetrapacsd chooses the configuration as for the server. Exit status: 0 done, 1 the\n"
  "database refused (a duplicate name, an unknown token, an unreadable index), 2 bad usage.\n";

static void iso(double t, char *buf, size_t n)
{
  if (t <= 0) { snprintf(buf, n, "-"); return; }
  time_t s = (time_t)t;
  struct tm tm;
  gmtime_r(&s, &tm);
  strftime(buf, n, "%Y-%m-%dT%H:%M:%SZ", &tm);
}

static int print_token(void *arg, const struct auth_token *t)
{
  (void)arg;
  char c[32], u[32], r[32];
  iso(t->created_at, c, sizeof c);
  iso(t->last_used_at, u, sizeof u);
  iso(t->revoked_at, r, sizeof r);
  printf("%-5lld %-24s %-6s %-21s %-21s %s\n", (long long)t->id, t->name, auth_role_name(t->role), c, u, r);
  return 0;
}

static int usage_error(const char *msg, const char *arg)
{
  fprintf(stderr, "tetrapacsd token: %s%s%s\n%s", msg, arg ? " " : "", arg ? arg : "", token_usage);
  return 2;
}

/* argv[0] is "token". The flags other than --role and --name (and a revoke's NAME|ID) go to
 * cfg_from_args, so --config and --data-dir mean what they mean for the server. */
static int token_main(int argc, char **argv)
{
  static struct cfg cfg;
  char *cargv[256];
  int cargc = 0;
  const char *sub = argc > 1 ? argv[1] : NULL, *role = NULL, *name = NULL, *which = NULL;
  if (!sub) return usage_error("a subcommand is needed:", "create, list or revoke");
  if (!strcmp(sub, "--help") || !strcmp(sub, "-h")) { fputs(token_usage, stdout); return 0; }
  if (strcmp(sub, "create") && strcmp(sub, "list") && strcmp(sub, "revoke")) return usage_error("unknown subcommand", sub);
  cargv[cargc++] = "tetrapacsd";
  for (int i = 2; i < argc; i++) {
    const char *a = argv[i];
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) { fputs(token_usage, stdout); return 0; }
    const char **mine = !strncmp(a, "--role", 6) && (a[6] == 0 || a[6] == '=') ? &role
                        : !strncmp(a, "--name", 6) && (a[6] == 0 || a[6] == '=') ? &name : NULL;
    if (mine) {
      if (a[6] == '=') *mine = a + 7;
      else if (i + 1 < argc) *mine = argv[++i];
      else return usage_error("a value is needed after", a);
      continue;
    }
    if (strncmp(a, "--", 2) != 0) {  /* revoke's NAME|ID */
      if (strcmp(sub, "revoke") || which) return usage_error("unexpected argument", a);
      which = a;
      continue;
    }
    if (cargc + 2 >= (int)(sizeof cargv / sizeof cargv[0])) return usage_error("too many arguments", NULL);
    cargv[cargc++] = argv[i];
    if (!strchr(a, '=') && i + 1 < argc) cargv[cargc++] = argv[++i];
  }
  if ((role || name) && strcmp(sub, "create")) return usage_error("--role and --name belong to create, not", sub);
  enum auth_role r = AUTH_ROLE_NONE;
  if (!strcmp(sub, "create")) {
    if (!role) return usage_error("create needs --role read or --role admin", NULL);
    if ((r = auth_role_parse(role)) == AUTH_ROLE_NONE) return usage_error("unknown role (read or admin):", role);
    if (name && !auth_name_ok(name))
      return usage_error("bad --name (1 to 63 characters of A-Z a-z 0-9 . _ -, not only digits):", name);
  }
  if (!strcmp(sub, "revoke") && !which) return usage_error("revoke needs the token's NAME or ID", NULL);
  cargv[cargc] = NULL;
  char err[1024] = "";
  int rc = cfg_from_args(&cfg, cargc, cargv, err, sizeof err);
  if (rc == 1) return 0;
  if (rc) return usage_error("configuration error:", err);
  log_set_level(cfg.log_level > LOGL_WARN ? cfg.log_level : LOGL_WARN);

  /* the index opened the normal way first: a new data directory gets the schema, an older
   * index its migrations, a newer one is refused */
  char path[4200];
  snprintf(path, sizeof path, "%s/index.sqlite", cfg.data_dir);
  struct idx *ix = NULL;
  if ((rc = idx_sqlite_open(path, &ix, err, sizeof err))) {
    fprintf(stderr, "tetrapacsd token: cannot open the index %s: %s\n", path, err);
    return 1;
  }
  idx_close(ix);

  if (!strcmp(sub, "create")) {
    char secret[AUTH_TOKEN_LEN + 1];
    struct auth_token t;
    if ((rc = auth_token_create(path, r, name, secret, &t, err, sizeof err))) {
      fprintf(stderr, "tetrapacsd token create: %s\n", err);
      return rc == TP_EINVAL ? 2 : 1;
    }
    printf("%s\n", secret);
    fflush(stdout);
    fprintf(stderr, "token created id=%lld name=%s role=%s: it is shown only now (the index keeps its SHA-256)\n",
            (long long)t.id, t.name, auth_role_name(t.role));
    return 0;
  }
  if (!strcmp(sub, "list")) {
    printf("%-5s %-24s %-6s %-21s %-21s %s\n", "id", "name", "role", "created", "last_used", "revoked");
    if ((rc = auth_token_list(path, print_token, NULL, err, sizeof err))) {
      fprintf(stderr, "tetrapacsd token list: %s\n", err);
      return 1;
    }
    return 0;
  }
  struct auth_token t;
  int was = 0;
  if ((rc = auth_token_revoke(path, which, &t, &was, err, sizeof err))) {
    fprintf(stderr, "tetrapacsd token revoke: %s\n", err);
    return 1;
  }
  char when[32];
  iso(t.revoked_at, when, sizeof when);
  fprintf(stderr, "token %s id=%lld name=%s revoked_at=%s\n", was ? "was already revoked" : "revoked", (long long)t.id,
          t.name, when);
  return 0;
}

int main(int argc, char **argv)
{
  static struct cfg cfg;
  char err[1024] = "";
  if (argc > 1 && strcmp(argv[1], "token") == 0) return token_main(argc - 1, argv + 1);
  int rc = cfg_from_args(&cfg, argc, argv, err, sizeof err);
  if (rc == 1) {
    for (int i = 1; i < argc; i++)
      if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
        fputs("\nThe REST API's bearer tokens: tetrapacsd token create|list|revoke (tetrapacsd token --help).\n", stdout);
        break;
      }
    return 0;
  }
  if (rc) {
    log_error("main", "configuration error: %s", err);
    fputs(cfg_usage(), stderr);
    return 2;
  }
  return srv_run(&cfg);
}
