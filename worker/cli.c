/* cli: the commands' option table over getopt_long, their --help written from the table, the
 * value parsers they share, and the progress lines on stderr (cli.h). */
#include "cli.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "clock.h"
#include "tp_err.h"
#include "version.h"
#include "wevent.h"

/* ids of the options every command has (a command's own ids are > 0) */
enum { ID_HELP = 10001, ID_QUIET, ID_PROGRESS };

static const struct cli_opt common[] = {
  {ID_QUIET, "quiet", 'q', NULL, "no progress lines on stderr", 0},
  {ID_PROGRESS, "progress", 0, "text|json|none",
   "progress on stderr: human lines (default), JSON event lines\n"
   "(proto/worker-events.schema.json) or none", 0},
  {ID_HELP, "help", 'h', NULL, "this help", 0},
  {0, NULL, 0, NULL, NULL, 0},
};

/* whether common option t belongs to cmd */
static int shown(const struct cli_cmd *cmd, const struct cli_opt *t)
{
  return !cmd->no_progress || t->id == ID_HELP;
}

void cli_init(struct cli *c, const struct cli_cmd *cmd, int argc, char **argv)
{
  memset(c, 0, sizeof *c);
  c->cmd = cmd;
  c->argc = argc;
  c->argv = argv;
  c->progress = CLI_PROGRESS_TEXT;
  int n = 0;
  size_t s = 0;
  c->so[s++] = ':'; /* a missing value is ':' , not '?', and getopt says nothing itself */
  for (int pass = 0; pass < 2; pass++) {
    const struct cli_opt *t = pass ? common : cmd->opts;
    for (; t->id && n < CLI_MAX_OPTS + 3; t++) {
      if (pass && !shown(cmd, t)) continue;
      c->lo[n++] = (struct option){t->name, t->arg ? required_argument : no_argument, NULL, t->id};
      if (t->short_name && s + 3 < sizeof c->so) {
        c->so[s++] = t->short_name;
        if (t->arg) c->so[s++] = ':';
      }
    }
  }
  c->lo[n] = (struct option){0, 0, 0, 0};
  c->so[s] = 0;
  optind = 0; /* glibc: a full re-initialisation (a test may parse several times) */
  opterr = 0;
}

static const struct cli_opt *by_short(const struct cli_cmd *cmd, int ch)
{
  for (int pass = 0; pass < 2; pass++)
    for (const struct cli_opt *t = pass ? common : cmd->opts; t->id; t++)
      if (t->short_name == ch) return t;
  return NULL;
}

static const struct cli_opt *by_id(const struct cli_cmd *cmd, int id)
{
  for (int pass = 0; pass < 2; pass++)
    for (const struct cli_opt *t = pass ? common : cmd->opts; t->id; t++)
      if (t->id == id) return t;
  return NULL;
}

int cli_next(struct cli *c)
{
  for (;;) {
    int li = -1;
    int ch = getopt_long(c->argc, c->argv, c->so, c->lo, &li);
    if (ch == -1) {
      c->ops = c->argv + optind;
      c->nops = c->argc - optind;
      return CLI_DONE;
    }
    const char *given = optind > 0 && optind <= c->argc ? c->argv[optind - 1] : "?";
    if (ch == '?') {
      const struct cli_opt *f = optopt > 255 ? by_id(c->cmd, optopt) : NULL;
      if (f) c->status = cli_usage_error(c, "option '--%s' takes no value", f->name); /* --flag=x */
      else if (optopt) c->status = cli_usage_error(c, "unknown option '-%c'", optopt);
      else c->status = cli_usage_error(c, "unknown option '%s'", given);
      return CLI_EXIT;
    }
    if (ch == ':') {
      const struct cli_opt *t = optopt ? (optopt > 255 ? by_id(c->cmd, optopt) : by_short(c->cmd, optopt)) : NULL;
      c->status = cli_usage_error(c, "option '%s%s' needs a value", t ? "--" : "", t ? t->name : given);
      return CLI_EXIT;
    }
    const struct cli_opt *t = ch > 255 ? by_id(c->cmd, ch) : by_short(c->cmd, ch);
    if (!t) {
      c->status = cli_usage_error(c, "unknown option '%s'", given);
      return CLI_EXIT;
    }
    c->val = optarg;
    c->opt = t->name;
    if (t->id == ID_HELP) {
      cli_help(c->cmd, stdout);
      c->status = 0;
      return CLI_EXIT;
    } else if (t->id == ID_QUIET) {
      c->progress = CLI_PROGRESS_NONE;
    } else if (t->id == ID_PROGRESS) {
      if (!strcmp(optarg, "text")) c->progress = CLI_PROGRESS_TEXT;
      else if (!strcmp(optarg, "json")) c->progress = CLI_PROGRESS_JSON;
      else if (!strcmp(optarg, "none")) c->progress = CLI_PROGRESS_NONE;
      else {
        c->status = cli_bad_value(c, "text, json or none");
        return CLI_EXIT;
      }
    } else return t->id;
  }
}

/* ---- help ---- */

/* the synopsis, wrapped before 100 columns under the command's name */
void cli_synopsis(const struct cli_cmd *cmd, FILE *f)
{
  char head[64];
  int indent = snprintf(head, sizeof head, "usage: tetrapacs-worker %s", cmd->name);
  int col = indent;
  fputs(head, f);
  char item[160];
  for (int pass = 0; pass < 3; pass++) {
    const struct cli_opt *t = pass == 1 ? cmd->opts : common;
    if (pass == 0) { /* operands, then the required options, then the rest */
      snprintf(item, sizeof item, "%s", cmd->operands ? cmd->operands : "");
      if (item[0]) col += fprintf(f, " %s", item);
      for (t = cmd->opts; t->id; t++) {
        if (!t->required) continue;
        if (t->short_name) snprintf(item, sizeof item, "-%c %s", t->short_name, t->arg ? t->arg : "");
        else snprintf(item, sizeof item, "--%s%s%s", t->name, t->arg ? " " : "", t->arg ? t->arg : "");
        if (col + 1 + (int)strlen(item) > 99) col = fprintf(f, "\n%*s", indent, "") - 1;
        col += fprintf(f, " %s", item);
      }
      continue;
    }
    for (; t->id; t++) {
      if (t->required || (t->id > 10000 && !shown(cmd, t))) continue;
      if (t->short_name && t->arg) snprintf(item, sizeof item, "[-%c %s]", t->short_name, t->arg);
      else if (t->arg) snprintf(item, sizeof item, "[--%s %s]", t->name, t->arg);
      else if (t->short_name) snprintf(item, sizeof item, "[-%c|--%s]", t->short_name, t->name);
      else snprintf(item, sizeof item, "[--%s]", t->name);
      if (col + 1 + (int)strlen(item) > 99) col = fprintf(f, "\n%*s", indent, "") - 1;
      col += fprintf(f, " %s", item);
    }
  }
  fputc('\n', f);
}

static void opt_lines(const struct cli_cmd *cmd, const struct cli_opt *t, FILE *f)
{
  for (; t->id; t++) {
    if (t->id > 10000 && !shown(cmd, t)) continue;
    char lhs[96];
    if (t->short_name)
      snprintf(lhs, sizeof lhs, "-%c, --%s%s%s", t->short_name, t->name, t->arg ? " " : "", t->arg ? t->arg : "");
    else snprintf(lhs, sizeof lhs, "    --%s%s%s", t->name, t->arg ? " " : "", t->arg ? t->arg : "");
    fprintf(f, "  %-26s", lhs);
    if (strlen(lhs) >= 26) fprintf(f, "\n  %-26s", "");
    for (const char *h = t->help; *h; h++) {
      if (*h == '\n') fprintf(f, "\n  %-26s", "");
      else fputc(*h, f);
    }
    fputc('\n', f);
  }
}

void cli_help(const struct cli_cmd *cmd, FILE *f)
{
  cli_synopsis(cmd, f);
  if (cmd->operand_help) fprintf(f, "%s", cmd->operand_help);
  fprintf(f, "options (--name=value or --name value):\n");
  opt_lines(cmd, cmd->opts, f);
  opt_lines(cmd, common, f);
  if (cmd->notes) fprintf(f, "%s", cmd->notes);
}

int cli_usage_error(const struct cli *c, const char *fmt, ...)
{
  va_list ap;
  fprintf(stderr, "tetrapacs-worker %s: ", c->cmd->name);
  va_start(ap, fmt);
  vfprintf(stderr, fmt, ap);
  va_end(ap);
  fputc('\n', stderr);
  cli_synopsis(c->cmd, stderr);
  fprintf(stderr, "(tetrapacs-worker %s --help for the options)\n", c->cmd->name);
  return tp_err_exit(TP_EINVAL);
}

int cli_bad_value(const struct cli *c, const char *why)
{
  return cli_usage_error(c, "bad value '%s' for --%s: %s", c->val ? c->val : "", c->opt ? c->opt : "?", why);
}

/* ---- values ---- */

int cli_num(const char *s, double lo, double hi, double *out)
{
  char *end;
  if (!s || !*s) return -1;
  errno = 0;
  double v = strtod(s, &end);
  if (end == s || *end || errno || !isfinite(v) || !(v >= lo && v <= hi)) return -1;
  *out = v;
  return 0;
}

int cli_int(const char *s, long lo, long hi, int *out)
{
  char *end;
  if (!s || !*s) return -1;
  errno = 0;
  long v = strtol(s, &end, 10);
  if (end == s || *end || errno || v < lo || v > hi || v < -2147483647L || v > 2147483647L) return -1;
  *out = (int)v;
  return 0;
}

int cli_triple(const char *s, double out[3])
{
  double v[3];
  const char *p = s;
  if (!s) return -1;
  for (int a = 0; a < 3; a++) {
    char *end;
    errno = 0;
    v[a] = strtod(p, &end);
    if (end == p || errno || !isfinite(v[a])) return -1;
    if (a < 2 && *end != ',') return -1;
    if (a == 2 && *end) return -1;
    p = end + 1;
  }
  memcpy(out, v, sizeof v);
  return 0;
}

/* one label 1..255 at *p, advancing *p */
static int label_at(const char **p, int *out)
{
  char *end;
  if (**p < '0' || **p > '9') return -1;
  long l = strtol(*p, &end, 10);
  if (end == *p || l < 1 || l > 255) return -1;
  *p = end;
  *out = (int)l;
  return 0;
}

int cli_label_pairs(const char *s, int *a, int *b, int max, int *n)
{
  int k = 0, la, lb;
  const char *p = s;
  if (!s || !*s) return -1;
  for (;;) {
    if (k >= max || label_at(&p, &la)) return -1;
    lb = la;
    if (*p == ':') {
      p++;
      if (label_at(&p, &lb)) return -1;
    }
    a[k] = la;
    b[k] = lb;
    k++;
    if (!*p) break;
    if (*p != ',') return -1;
    p++;
  }
  *n = k;
  return 0;
}

static int ends_with(const char *s, const char *suf)
{
  size_t n = strlen(s), m = strlen(suf);
  return n > m && !strcmp(s + n - m, suf);
}

int cli_is_nifti_name(const char *path)
{
  return path && (ends_with(path, ".nii") || ends_with(path, ".nii.gz"));
}

/* ---- progress ---- */

void cli_progress_init(struct cli_progress *p, const struct cli *c, const char *const *stages, int nstages)
{
  memset(p, 0, sizeof *p);
  p->cmd = c->cmd->name;
  p->mode = c->progress;
  p->stages = stages;
  p->nstages = nstages;
  p->t0 = p->stage_t0 = p->last = clock_now();
  if (p->mode == CLI_PROGRESS_JSON) {
    struct wevent ev;
    memset(&ev, 0, sizeof ev);
    ev.kind = WEV_START;
    ev.job_id = 1;
    ev.pid = (long)getpid();
    snprintf(ev.version, sizeof ev.version, "%s", TP_VERSION);
    wevent_write(stderr, &ev, NULL);
  }
}

/* the command's fraction when stage is at f of itself (stages outside the list: -1) */
static double whole(const struct cli_progress *p, const char *stage, double f)
{
  for (int i = 0; i < p->nstages; i++)
    if (!strcmp(p->stages[i], stage)) return (i + fmin(1.0, fmax(0.0, f))) / p->nstages;
  return -1;
}

void cli_progress_fn(void *ctx, const char *stage, double frac)
{
  struct cli_progress *p = ctx;
  double now = clock_now(), w = whole(p, stage, frac);
  if (p->mode == CLI_PROGRESS_NONE) return;
  if (frac <= 0) p->stage_t0 = now;
  if (p->mode == CLI_PROGRESS_TEXT) {
    /* a stage's start and end always; in between at most one line a second */
    if (frac > 0 && frac < 1 && now - p->last < 1.0) return;
    p->last = now;
    if (frac <= 0) fprintf(stderr, "tetrapacs-worker %s: [%7.1f s] %s ...\n", p->cmd, now - p->t0, stage);
    else if (frac >= 1)
      fprintf(stderr, "tetrapacs-worker %s: [%7.1f s] %s done in %.1f s%s", p->cmd, now - p->t0, stage,
              now - p->stage_t0, w >= 0 ? "" : "\n");
    else fprintf(stderr, "tetrapacs-worker %s: [%7.1f s] %s %3.0f %%%s", p->cmd, now - p->t0, stage, 100 * frac,
                 w >= 0 ? "" : "\n");
    if (frac > 0 && w >= 0) fprintf(stderr, " (%.0f %% of the command)\n", 100 * w);
    return;
  }
  struct wevent ev;
  memset(&ev, 0, sizeof ev);
  ev.job_id = 1;
  snprintf(ev.stage, sizeof ev.stage, "%s", stage);
  if (frac <= 0) {
    ev.kind = WEV_STAGE;
    wevent_write(stderr, &ev, NULL);
    return;
  }
  if (frac >= 1) {
    ev.kind = WEV_STAGE_DONE;
    ev.seconds = now - p->stage_t0;
    wevent_write(stderr, &ev, NULL);
  }
  if (w < 0) return;
  w = round(w * 1e4) / 1e4;
  /* never backwards (a profile may run the level set twice); at most one line per 1 % */
  if (w < p->fraction || (frac < 1 && w < p->fraction + 0.01)) return;
  p->fraction = w;
  ev.kind = WEV_PROGRESS;
  ev.fraction = w;
  wevent_write(stderr, &ev, NULL);
}

void cli_progress_warn(struct cli_progress *p, const char *stage, const char *msg)
{
  if (p->mode != CLI_PROGRESS_JSON) {
    fprintf(stderr, "tetrapacs-worker %s: %s\n", p->cmd, msg);
    return;
  }
  struct wevent ev;
  memset(&ev, 0, sizeof ev);
  ev.kind = WEV_WARNING;
  ev.job_id = 1;
  snprintf(ev.stage, sizeof ev.stage, "%s", stage);
  snprintf(ev.message, sizeof ev.message, "%s", msg);
  wevent_write(stderr, &ev, NULL);
}
