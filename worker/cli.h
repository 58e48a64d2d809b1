/* cli: the worker commands' one option parser and one output convention, so that the GNU
 * conventions and the progress lines cannot drift between commands.
 *
 * Options: a command describes its options in a table (struct cli_opt) and reads them with
 * cli_next, a loop over getopt_long: `--name=value` and `--name value`, `-o value` and `-ovalue`,
 * operands anywhere (argument permutation), `--` ends the options. The table also writes the
 * command's --help (synopsis with every option, then one line per option), so the help cannot
 * miss an option. Every command gets --help (-h), --quiet (-q) and --progress text|json|none.
 *
 * Output: the result is one JSON object on stdout (cmd_print_json); progress goes to stderr
 * (struct cli_progress, a pipe_progress callback): by default human lines (stage, fraction,
 * elapsed seconds), nothing with --quiet, and with --progress json the event lines of
 * proto/worker-events.schema.json (wevent.h; "job" is 1 for an offline command).
 *
 * Usage errors (unknown option, missing or bad value, missing operand) print the message and the
 * synopsis on stderr and give exit status 2 (TP_EINVAL). */
#ifndef CLI_H
#define CLI_H

#include <getopt.h>
#include <stdio.h>

#define CLI_MAX_OPTS 64

struct cli_opt {
  int id;              /* 256..9999, what cli_next returns for this option (above the
                          one-letter forms' char codes) */
  const char *name;    /* long name without "--" */
  char short_name;     /* 0, or the one-letter form ('o' for -o) */
  const char *arg;     /* the value's name in the help ("MM", "x,y,z"); NULL: a flag */
  const char *help;    /* its help line ('\n' continues on an indented line) */
  int required;        /* 1: shown without brackets in the synopsis (the command checks it) */
};

struct cli_cmd {
  const char *name;           /* "segment" */
  const char *operands;       /* synopsis of the operands: "INPUT..." */
  const char *operand_help;   /* lines about the operands, or NULL */
  const struct cli_opt *opts; /* ends with an entry of id 0 */
  const char *notes;          /* lines after the options, or NULL */
  int no_progress;            /* 1: no --quiet / --progress (run: its stdout is the event protocol) */
};

enum cli_progress_mode { CLI_PROGRESS_TEXT, CLI_PROGRESS_JSON, CLI_PROGRESS_NONE };

/* cli_next's returns besides an option's id */
#define CLI_DONE 0   /* options read: operands are argv[optind..] (c->ops, c->nops) */
#define CLI_EXIT (-1) /* stop now and return c->status (--help printed: 0; usage error: 2) */

struct cli {
  const struct cli_cmd *cmd;  /* borrowed */
  int argc;
  char **argv;                /* borrowed; getopt_long permutes it */
  const char *val;            /* the value of the option just returned (NULL for a flag) */
  const char *opt;            /* that option's long name, for messages */
  int status;                 /* with CLI_EXIT: the exit status to return */
  enum cli_progress_mode progress; /* --quiet / --progress */
  char **ops;                 /* with CLI_DONE: the operands (inside argv) */
  int nops;
  struct option lo[CLI_MAX_OPTS + 4];
  char so[2 * CLI_MAX_OPTS + 8];
};

/* Prepares c to read argv (argv[0] is the command's name). */
void cli_init(struct cli *c, const struct cli_cmd *cmd, int argc, char **argv);
/* The next option's id (value in c->val), CLI_DONE, or CLI_EXIT (--help, usage error). */
int cli_next(struct cli *c);
/* The whole help (synopsis, operands, options, notes) to f. */
void cli_help(const struct cli_cmd *cmd, FILE *f);
/* The synopsis line(s) only, to f. */
void cli_synopsis(const struct cli_cmd *cmd, FILE *f);
/* A usage error: "tetrapacs-worker CMD: MESSAGE", the synopsis and where the help is, on
 * stderr. Returns the exit status 2 (TP_EINVAL) for the command to return. */
int cli_usage_error(const struct cli *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* The usage error for a bad value of the option just read ("bad value 'V' for --NAME: WHY"). */
int cli_bad_value(const struct cli *c, const char *why);

/* ---- values (pure; 0 or -1, *out untouched on -1) ---- */

/* A whole-string number within [lo, hi]. */
int cli_num(const char *s, double lo, double hi, double *out);
/* A whole-string integer within [lo, hi]. */
int cli_int(const char *s, long lo, long hi, int *out);
/* Three comma-separated numbers "x,y,z" (finite, nothing else). */
int cli_triple(const char *s, double out[3]);
/* Label pairs "A[:B],..." (B = A when omitted), each label 1..255, at most max pairs: a[i] of the
 * first image against b[i] of the second; *n receives the count. */
int cli_label_pairs(const char *s, int *a, int *b, int max, int *n);
/* 1 if path ends in ".nii" or ".nii.gz", else 0. */
int cli_is_nifti_name(const char *path);

/* ---- progress on stderr ---- */

struct cli_progress {
  const char *cmd;            /* "segment", for the text lines */
  enum cli_progress_mode mode;
  const char *const *stages;  /* the command's stages in order (for the fraction); borrowed */
  int nstages;
  double t0, stage_t0, last;  /* clock_now() at start, stage start, last line */
  double fraction;            /* the last JSON fraction said */
};

/* Starts the clock; mode from c (cli_next done). JSON mode writes the start line. */
void cli_progress_init(struct cli_progress *p, const struct cli *c, const char *const *stages, int nstages);
/* A pipe_progress callback (ctx: struct cli_progress): a stage starts (0), moves, ends (1). */
void cli_progress_fn(void *ctx, const char *stage, double fraction);
/* A degraded result or another warning of stage, in the chosen mode (text: always, even --quiet
 * says nothing else). */
void cli_progress_warn(struct cli_progress *p, const char *stage, const char *msg);

#endif
