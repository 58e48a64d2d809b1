/* Unit tests of worker/cli.c, the commands' one option parser: --name=value and --name value,
 * -o value and -ovalue, operands anywhere and after --, flags, the common options (--quiet,
 * --progress, absent from a command without them), usage errors (unknown option, missing value, bad --progress) as exit status 2,
 * --help as 0; the value parsers (numbers, integers, x,y,z triples, label pairs A[:B], NIfTI
 * names) on good and bad input; and the synopsis naming every option. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "cli.h"

enum { X_OUT = 256, X_NUM, X_FLAG, X_SEED };

static const struct cli_opt opts[] = {
  {X_OUT, "output", 'o', "FILE", "output", 1},
  {X_NUM, "num", 0, "N", "a number", 0},
  {X_FLAG, "flag", 0, NULL, "a flag", 0},
  {X_SEED, "seed-mm", 0, "x,y,z", "a seed", 0},
  {0, NULL, 0, NULL, NULL, 0},
};

static const struct cli_cmd cmd = {"test", "IN...", NULL, opts, NULL, 0};

/* parses the NULL-terminated words (argv[0] = "test"); the ids in got[], values in vals[] */
struct run {
  int ids[16], n, last;
  const char *vals[16];
  char *argv[32];
  struct cli c;
};

static void parse(struct run *r, const char *w0, ...)
{
  va_list ap;
  int argc = 0;
  r->argv[argc++] = "test";
  va_start(ap, w0);
  for (const char *w = w0; w; w = va_arg(ap, const char *)) r->argv[argc++] = (char *)w;
  va_end(ap);
  r->argv[argc] = NULL;
  r->n = 0;
  cli_init(&r->c, &cmd, argc, r->argv);
  int id;
  while ((id = cli_next(&r->c)) > 0 && r->n < 16) {
    r->ids[r->n] = id;
    r->vals[r->n++] = r->c.val;
  }
  r->last = id;
}

static void forms(void **state)
{
  (void)state;
  struct run r;
  parse(&r, "--num=3", "in1", "--num", "4", "-o", "a.nii", "-ob.nii", "--output=c.nii", "in2", "--flag", NULL);
  assert_int_equal(r.last, CLI_DONE);
  assert_int_equal(r.n, 6);
  assert_int_equal(r.ids[0], X_NUM);
  assert_string_equal(r.vals[0], "3");
  assert_string_equal(r.vals[1], "4");
  assert_int_equal(r.ids[2], X_OUT);
  assert_string_equal(r.vals[2], "a.nii");
  assert_string_equal(r.vals[3], "b.nii");
  assert_string_equal(r.vals[4], "c.nii");
  assert_int_equal(r.ids[5], X_FLAG);
  assert_null(r.vals[5]);
  assert_int_equal(r.c.nops, 2);
  assert_string_equal(r.c.ops[0], "in1");
  assert_string_equal(r.c.ops[1], "in2");
  assert_int_equal(r.c.progress, CLI_PROGRESS_TEXT);
  /* a value that looks like an option, and operands after -- */
  parse(&r, "--seed-mm=-1,-2,3", "--", "--flag", NULL);
  assert_int_equal(r.last, CLI_DONE);
  assert_int_equal(r.n, 1);
  assert_string_equal(r.vals[0], "-1,-2,3");
  assert_int_equal(r.c.nops, 1);
  assert_string_equal(r.c.ops[0], "--flag");
  parse(&r, "--seed-mm", "-1,-2,3", NULL);
  assert_int_equal(r.n, 1);
  assert_string_equal(r.vals[0], "-1,-2,3");
}

static void common_options(void **state)
{
  (void)state;
  struct run r;
  parse(&r, "-q", "x", NULL);
  assert_int_equal(r.last, CLI_DONE);
  assert_int_equal(r.n, 0);
  assert_int_equal(r.c.progress, CLI_PROGRESS_NONE);
  parse(&r, "--progress=json", NULL);
  assert_int_equal(r.c.progress, CLI_PROGRESS_JSON);
  parse(&r, "--progress", "none", NULL);
  assert_int_equal(r.c.progress, CLI_PROGRESS_NONE);
  parse(&r, "--progress=loud", NULL);
  assert_int_equal(r.last, CLI_EXIT);
  assert_int_equal(r.c.status, 2);
}

/* a command without progress options (run): -q and --progress are unknown, --help is not */
static void no_progress(void **state)
{
  (void)state;
  static const struct cli_opt none[] = {{0, NULL, 0, NULL, NULL, 0}};
  static const struct cli_cmd bare = {"bare", "X", NULL, none, NULL, 1};
  char *argv[] = {"bare", "-q", NULL}, *argv2[] = {"bare", "--progress=json", NULL}, *argv3[] = {"bare", "x", NULL};
  struct cli c;
  cli_init(&c, &bare, 2, argv);
  assert_int_equal(cli_next(&c), CLI_EXIT);
  assert_int_equal(c.status, 2);
  cli_init(&c, &bare, 2, argv2);
  assert_int_equal(cli_next(&c), CLI_EXIT);
  assert_int_equal(c.status, 2);
  cli_init(&c, &bare, 2, argv3);
  assert_int_equal(cli_next(&c), CLI_DONE);
  assert_int_equal(c.nops, 1);
  char *buf = NULL;
  size_t n = 0;
  FILE *f = open_memstream(&buf, &n);
  assert_non_null(f);
  cli_help(&bare, f);
  fclose(f);
  assert_null(strstr(buf, "--quiet"));
  assert_null(strstr(buf, "--progress"));
  assert_non_null(strstr(buf, "[-h|--help]"));
  free(buf);
}

static void errors(void **state)
{
  (void)state;
  struct run r;
  parse(&r, "--bogus", NULL);
  assert_int_equal(r.last, CLI_EXIT);
  assert_int_equal(r.c.status, 2);
  parse(&r, "--bogus=1", NULL);
  assert_int_equal(r.last, CLI_EXIT);
  assert_int_equal(r.c.status, 2);
  parse(&r, "-z", NULL);
  assert_int_equal(r.last, CLI_EXIT);
  assert_int_equal(r.c.status, 2);
  parse(&r, "--num", NULL);
  assert_int_equal(r.last, CLI_EXIT);
  assert_int_equal(r.c.status, 2);
  parse(&r, "-o", NULL);
  assert_int_equal(r.last, CLI_EXIT);
  assert_int_equal(r.c.status, 2);
  parse(&r, "--flag=1", NULL); /* a flag takes no value */
  assert_int_equal(r.last, CLI_EXIT);
  assert_int_equal(r.c.status, 2);
  parse(&r, "--seed", "1,2,3", NULL); /* an abbreviation: unique, so accepted (GNU) */
  assert_int_equal(r.last, CLI_DONE);
  assert_int_equal(r.ids[0], X_SEED);
  parse(&r, "-x", NULL);
  assert_int_equal(r.last, CLI_EXIT);
  assert_int_equal(r.c.status, 2);
  /* --help: printed, exit 0, whatever follows */
  parse(&r, "--help", "--bogus", NULL);
  assert_int_equal(r.last, CLI_EXIT);
  assert_int_equal(r.c.status, 0);
}

static void values(void **state)
{
  (void)state;
  double d = 7, t[3] = {9, 9, 9};
  int i = 7, a[4], b[4], n = 0;
  assert_int_equal(cli_num("2.5", 0, 10, &d), 0);
  assert_true(d == 2.5);
  assert_int_equal(cli_num("11", 0, 10, &d), -1);
  assert_int_equal(cli_num("2x", 0, 10, &d), -1);
  assert_int_equal(cli_num("", 0, 10, &d), -1);
  assert_int_equal(cli_num("nan", -1e9, 1e9, &d), -1);
  assert_int_equal(cli_num("inf", -1e300, 1e300, &d), -1);
  assert_true(d == 2.5);
  assert_int_equal(cli_int("12", 0, 100, &i), 0);
  assert_int_equal(i, 12);
  assert_int_equal(cli_int("1.5", 0, 100, &i), -1);
  assert_int_equal(cli_int("-1", 0, 100, &i), -1);
  assert_int_equal(cli_int("99999999999", 0, 2147483647L, &i), -1);
  assert_int_equal(i, 12);
  assert_int_equal(cli_triple("-1.5,2,3e1", t), 0);
  assert_true(t[0] == -1.5 && t[1] == 2 && t[2] == 30);
  assert_int_equal(cli_triple("1,2", t), -1);
  assert_int_equal(cli_triple("1,2,3,4", t), -1);
  assert_int_equal(cli_triple("1,,3", t), -1);
  assert_int_equal(cli_triple("1;2;3", t), -1);
  assert_int_equal(cli_triple("1,2,3 ", t), -1);
  assert_true(t[0] == -1.5);
  assert_int_equal(cli_label_pairs("1:5,2,3:3", a, b, 4, &n), 0);
  assert_int_equal(n, 3);
  assert_int_equal(a[0], 1);
  assert_int_equal(b[0], 5);
  assert_int_equal(a[1], 2);
  assert_int_equal(b[1], 2);
  assert_int_equal(a[2], 3);
  assert_int_equal(b[2], 3);
  assert_int_equal(cli_label_pairs("0:1", a, b, 4, &n), -1);
  assert_int_equal(cli_label_pairs("1:256", a, b, 4, &n), -1);
  assert_int_equal(cli_label_pairs("1:", a, b, 4, &n), -1);
  assert_int_equal(cli_label_pairs("1,", a, b, 4, &n), -1);
  assert_int_equal(cli_label_pairs("-1", a, b, 4, &n), -1);
  assert_int_equal(cli_label_pairs("1,2,3,4,5", a, b, 4, &n), -1);
  assert_int_equal(n, 3);
  assert_true(cli_is_nifti_name("a.nii"));
  assert_true(cli_is_nifti_name("dir/a.nii.gz"));
  assert_false(cli_is_nifti_name("a.txt"));
  assert_false(cli_is_nifti_name("a.nii.txt"));
  assert_false(cli_is_nifti_name(".nii"));
  assert_false(cli_is_nifti_name("a.gz"));
}

static void synopsis(void **state)
{
  (void)state;
  char *buf = NULL;
  size_t n = 0;
  FILE *f = open_memstream(&buf, &n);
  assert_non_null(f);
  cli_synopsis(&cmd, f);
  fclose(f);
  assert_non_null(strstr(buf, "usage: tetrapacs-worker test IN... -o FILE"));
  const char *want[] = {"[--num N]", "[--flag]", "[--seed-mm x,y,z]", "[-q|--quiet]", "[--progress text|json|none]",
                        "[-h|--help]"};
  for (size_t i = 0; i < sizeof want / sizeof want[0]; i++)
    if (!strstr(buf, want[i])) fail_msg("synopsis lacks %s: %s", want[i], buf);
  free(buf);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(forms), cmocka_unit_test(common_options), cmocka_unit_test(no_progress), cmocka_unit_test(errors),
    cmocka_unit_test(values), cmocka_unit_test(synopsis),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
