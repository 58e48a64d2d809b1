/* Unit tests for server/cfg.c: defaults, the checked-in deploy/tetrapacs.json, JSON errors,
 * flags overriding the file, the allow-list. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <cmocka.h>

#include "cfg.h"
#include "sched.h"
#include "tp_err.h"
#include "tp_test.h"

static char err[1024];

static void defaults_match_contract(void **state)
{
  (void)state;
  struct cfg c;
  cfg_defaults(&c);
  assert_string_equal(c.aet, "TETRAPACS");
  assert_string_equal(c.dicom_bind, "0.0.0.0");
  assert_int_equal(c.dicom_port, 11112);
  assert_int_equal(c.http_port, 8080);
  assert_string_equal(c.data_dir, "./var");
  assert_int_equal(c.log_level, LOGL_INFO);
  assert_int_equal(c.max_associations, 16);
  assert_int_equal(c.max_pdu, 262144);
  assert_int_equal(c.association_timeout_s, 60);
  assert_int_equal(c.shutdown_grace_s, 30);
  assert_int_equal(c.stable_age_s, 60);
  assert_int_equal(c.min_free_mb, 500);
  assert_int_equal(c.duplicates, CFG_DUP_KEEP);
  assert_int_equal(c.sync, CFG_SYNC_FILE);
  assert_int_equal(c.n_allowed, 0);
  assert_true(c.hit_target == SCHED_HIT_TARGET);
}

/* The shipped file must load and equal the built-in defaults (tests run from the root). */
static void shipped_file_equals_defaults(void **state)
{
  (void)state;
  struct cfg a, b;
  cfg_defaults(&a);
  cfg_defaults(&b);
  char path[4096];
  snprintf(path, sizeof path, "%s/deploy/tetrapacs.json", tp_test_root());
  assert_int_equal(cfg_load_file(&b, path, err, sizeof err), 0);
  assert_memory_equal(&a, &b, sizeof a);
}

static void json_errors(void **state)
{
  (void)state;
  struct cfg c;
  cfg_defaults(&c);
  assert_int_equal(cfg_load_text(&c, "{\"aet\": \"X\", \"colour\": 1}", "t", err, sizeof err), TP_ECONFIG);
  assert_non_null(strstr(err, "unknown key \"colour\""));
  assert_int_equal(cfg_load_text(&c, "{\"dicom_port\": \"11112\"}", "t", err, sizeof err), TP_ECONFIG);
  assert_non_null(strstr(err, "dicom_port"));
  assert_int_equal(cfg_load_text(&c, "{\"dicom_port\": 1.5}", "t", err, sizeof err), TP_ECONFIG);
  assert_int_equal(cfg_load_text(&c, "{\"dicom_port\": 70000}", "t", err, sizeof err), TP_ECONFIG);
  assert_non_null(strstr(err, "out of range"));
  assert_int_equal(cfg_load_text(&c, "{\"max_pdu\": 65536}", "t", err, sizeof err), TP_ECONFIG);
  assert_int_equal(cfg_load_text(&c, "{\"duplicates\": \"merge\"}", "t", err, sizeof err), TP_ECONFIG);
  assert_int_equal(cfg_load_text(&c, "{\"sync\": \"none\"}", "t", err, sizeof err), TP_ECONFIG);
  assert_non_null(strstr(err, "file or filesystem"));
  assert_int_equal(cfg_load_text(&c, "{\"log_level\": \"loud\"}", "t", err, sizeof err), TP_ECONFIG);
  assert_int_equal(cfg_load_text(&c, "{\"aet\": \"WAY_TOO_LONG_AE_TITLE\"}", "t", err, sizeof err), TP_ECONFIG);
  assert_int_equal(cfg_load_text(&c, "{\"bind\": \"localhost\"}", "t", err, sizeof err), TP_ECONFIG);
  assert_int_equal(cfg_load_text(&c, "{\"allowed_callers\": [{\"aet\": \"A\"}]}", "t", err, sizeof err), TP_ECONFIG);
  assert_int_equal(cfg_load_text(&c, "{\"hit_target\": 1}", "t", err, sizeof err), TP_ECONFIG);
  assert_non_null(strstr(err, "hit_target"));
  assert_int_equal(cfg_load_text(&c, "{\"hit_target\": -0.1}", "t", err, sizeof err), TP_ECONFIG);
  assert_int_equal(cfg_load_text(&c, "[1, 2]", "t", err, sizeof err), TP_ECONFIG);
  assert_int_equal(cfg_load_text(&c, "{\"aet\": ", "t", err, sizeof err), TP_ECONFIG);
  /* nothing of the failed loads leaked into a fresh config's valid keys */
  assert_int_equal(cfg_load_text(&c, "{\"aet\": \"PACS1\", \"allowed_callers\": [{\"aet\": \"MOD\", \"host\": \"*\"}]}",
                                 "t", err, sizeof err), 0);
  assert_string_equal(c.aet, "PACS1");
  assert_int_equal(c.n_allowed, 1);
}

static void flags_override_file(void **state)
{
  (void)state;
  char path[] = "/tmp/tp-cfg-test.XXXXXX";
  int fd = mkstemp(path);
  assert_true(fd >= 0);
  const char *json = "{\"aet\": \"FROMFILE\", \"dicom_port\": 4242, \"stable_age_s\": 5,"
                     " \"allowed_callers\": [{\"aet\": \"A\", \"host\": \"1.2.3.4\"}]}";
  assert_int_equal(write(fd, json, strlen(json)), (int)strlen(json));
  close(fd);
  struct cfg c;
  char *argv[] = {"tetrapacsd", "--config", path, "--dicom-port", "5000", "--aet=FLAG",
                  "--duplicates", "replace", "--log-level", "debug", "--allow", "SCU@127.0.0.1",
                  "--allow", "*@10.0.0.1", "--max-pdu", "131072", "--sync", "filesystem", "--hit-target", "0.9", NULL};
  int argc = (int)(sizeof argv / sizeof argv[0]) - 1;
  assert_int_equal(cfg_from_args(&c, argc, argv, err, sizeof err), 0);
  assert_string_equal(c.aet, "FLAG");
  assert_int_equal(c.dicom_port, 5000);
  assert_int_equal(c.stable_age_s, 5);        /* from the file */
  assert_int_equal(c.duplicates, CFG_DUP_REPLACE);
  assert_int_equal(c.log_level, LOGL_DEBUG);
  assert_int_equal(c.max_pdu, 131072);
  assert_int_equal(c.sync, CFG_SYNC_FS);
  assert_true(c.hit_target > 0.8999 && c.hit_target < 0.9001);
  assert_int_equal(c.n_allowed, 2);           /* --allow replaces the file's list */
  assert_true(cfg_caller_allowed(&c, "SCU", "127.0.0.1"));
  assert_false(cfg_caller_allowed(&c, "SCU", "127.0.0.2"));
  assert_false(cfg_caller_allowed(&c, "OTHER", "127.0.0.1"));
  assert_true(cfg_caller_allowed(&c, "ANY", "10.0.0.1"));
  /* ranges match by prefix (names and IPv6: allow_list_v6_names) */
  struct cfg r;
  cfg_defaults(&r);
  assert_int_equal(cfg_load_text(&r, "{\"allowed_callers\": [{\"aet\": \"ECHOSCU\", \"host\": \"127.0.0.0/8\"},"
                                 " {\"aet\": \"*\", \"host\": \"10.1.2.3/32\"}]}", "t", err, sizeof err), 0);
  assert_true(cfg_caller_allowed(&r, "ECHOSCU", "127.0.0.1"));
  assert_true(cfg_caller_allowed(&r, "ECHOSCU", "127.255.1.2"));
  assert_false(cfg_caller_allowed(&r, "ECHOSCU", "128.0.0.1"));
  assert_false(cfg_caller_allowed(&r, "OTHER", "127.0.0.1"));
  assert_true(cfg_caller_allowed(&r, "OTHER", "10.1.2.3"));
  assert_false(cfg_caller_allowed(&r, "OTHER", "10.1.2.4"));
  assert_false(cfg_caller_allowed(&r, "ECHOSCU", "localhost"));   /* a peer is an address, never a name */
  assert_int_equal(cfg_load_text(&r, "{\"allowed_callers\": [{\"aet\": \"E\", \"host\": \"1.2.3.4/33\"}]}", "t",
                                 err, sizeof err), TP_ECONFIG);

  char *bad1[] = {"tetrapacsd", "--config", path, "--dicom-port", "x", NULL};
  assert_int_equal(cfg_from_args(&c, 5, bad1, err, sizeof err), TP_ECONFIG);
  char *bad2[] = {"tetrapacsd", "--frobnicate", "1", NULL};
  assert_int_equal(cfg_from_args(&c, 3, bad2, err, sizeof err), TP_ECONFIG);
  assert_non_null(strstr(err, "--frobnicate"));
  char *bad3[] = {"tetrapacsd", "--config", "/nonexistent/tp.json", NULL};
  assert_int_equal(cfg_from_args(&c, 3, bad3, err, sizeof err), TP_ECONFIG);
  char *bad4[] = {"tetrapacsd", "--allow", "NOHOST", NULL};
  assert_int_equal(cfg_from_args(&c, 3, bad4, err, sizeof err), TP_ECONFIG);
  unlink(path);
}

/* allowed_callers with IPv6 addresses and ranges, IPv4-mapped peers, host names resolved at
 * load time (every address), names that do not resolve and malformed ranges refused. */
static void allow_list_v6_names(void **state)
{
  (void)state;
  struct cfg c;
  cfg_defaults(&c);
  assert_int_equal(cfg_load_text(&c, "{\"allowed_callers\": [{\"aet\": \"V6\", \"host\": \"::1\"},"
                                 " {\"aet\": \"ULA\", \"host\": \"fd00::/8\"}, {\"aet\": \"NET\", \"host\": \"10.0.0.0/8\"},"
                                 " {\"aet\": \"ODD\", \"host\": \"2001:db8::/33\"}, {\"aet\": \"ALL6\", \"host\": \"::/0\"}]}",
                                 "t", err, sizeof err), 0);
  assert_int_equal(c.n_allowed, 5);
  assert_true(cfg_caller_allowed(&c, "V6", "::1"));
  assert_true(cfg_caller_allowed(&c, "V6", "0:0:0:0:0:0:0:1"));   /* the same address, spelt out */
  assert_false(cfg_caller_allowed(&c, "V6", "::2"));
  assert_false(cfg_caller_allowed(&c, "V6", "127.0.0.1"));         /* ::1 is not 127.0.0.1 */
  assert_true(cfg_caller_allowed(&c, "ULA", "fd12:3456::9"));
  assert_true(cfg_caller_allowed(&c, "ULA", "fdff:ffff:ffff:ffff:ffff:ffff:ffff:ffff"));
  assert_false(cfg_caller_allowed(&c, "ULA", "fe80::1"));
  assert_false(cfg_caller_allowed(&c, "ULA", "fc00::1"));
  /* an IPv4-mapped peer (a dual-stack listener's view of an IPv4 caller) matches IPv4 entries */
  assert_true(cfg_caller_allowed(&c, "NET", "10.200.0.1"));
  assert_true(cfg_caller_allowed(&c, "NET", "::ffff:10.200.0.1"));
  assert_false(cfg_caller_allowed(&c, "NET", "::ffff:11.0.0.1"));
  assert_false(cfg_caller_allowed(&c, "NET", "::10.200.0.1"));      /* IPv4-compatible is not mapped */
  /* a prefix that is not a multiple of 8 */
  assert_true(cfg_caller_allowed(&c, "ODD", "2001:db8:7fff::1"));
  assert_false(cfg_caller_allowed(&c, "ODD", "2001:db8:8000::1"));
  assert_true(cfg_caller_allowed(&c, "ALL6", "2a00::5"));
  assert_false(cfg_caller_allowed(&c, "NOBODY", "::1"));
  assert_false(cfg_caller_allowed(&c, "V6", "not-an-address"));
  assert_false(cfg_caller_allowed(&c, "V6", NULL));

  /* a host name: resolved now, to every address (/etc/hosts: localhost is 127.0.0.1, maybe ::1) */
  cfg_defaults(&c);
  assert_int_equal(cfg_load_text(&c, "{\"allowed_callers\": [{\"aet\": \"ECHOSCU\", \"host\": \"localhost\"}]}", "t",
                                 err, sizeof err), 0);
  assert_int_equal(c.n_allowed, 1);
  assert_true(c.allowed[0].is_name);
  assert_true(c.allowed[0].n_addrs >= 1);
  assert_true(cfg_caller_allowed(&c, "ECHOSCU", "127.0.0.1"));
  assert_true(cfg_caller_allowed(&c, "ECHOSCU", "::ffff:127.0.0.1"));
  assert_false(cfg_caller_allowed(&c, "ECHOSCU", "127.0.0.2"));
  assert_false(cfg_caller_allowed(&c, "OTHER", "127.0.0.1"));
  /* a name that does not resolve is refused with the reason (.invalid never resolves, RFC 6761) */
  assert_int_equal(cfg_load_text(&c, "{\"allowed_callers\": [{\"aet\": \"E\", \"host\": \"no-such-host.invalid\"}]}",
                                 "t", err, sizeof err), TP_ECONFIG);
  assert_non_null(strstr(err, "no-such-host.invalid"));
  assert_non_null(strstr(err, "does not resolve"));
  char *bad[] = {"tetrapacsd", "--allow", "E@no-such-host.invalid", NULL};
  assert_int_equal(cfg_from_args(&c, 3, bad, err, sizeof err), TP_ECONFIG);
  assert_non_null(strstr(err, "does not resolve"));
  /* malformed addresses and ranges are not looked up as names */
  const char *malformed[] = {"::1/129", "fd00::/x", "1.2.3.4/33", "1.2.3.4/", "::g", "10.0.0.0/-1", "/8", "1.2.3/8"};
  for (size_t i = 0; i < sizeof malformed / sizeof malformed[0]; i++) {
    char text[256];
    snprintf(text, sizeof text, "{\"allowed_callers\": [{\"aet\": \"E\", \"host\": \"%s\"}]}", malformed[i]);
    assert_int_equal(cfg_load_text(&c, text, "t", err, sizeof err), TP_ECONFIG);
    assert_non_null(strstr(err, malformed[i]));
  }
  /* --allow with IPv6 entries (the '@' is the last one; an IPv6 address holds none) */
  char *v6[] = {"tetrapacsd", "--allow", "V6@::1", "--allow", "*@fd00::/8", NULL};
  assert_int_equal(cfg_from_args(&c, 5, v6, err, sizeof err), 0);
  assert_int_equal(c.n_allowed, 2);
  assert_true(cfg_caller_allowed(&c, "V6", "::1"));
  assert_true(cfg_caller_allowed(&c, "ANY", "fd00::77"));
  assert_false(cfg_caller_allowed(&c, "ANY", "::1"));
}

static void empty_allow_list_allows_everyone(void **state)
{
  (void)state;
  struct cfg c;
  cfg_defaults(&c);
  assert_true(cfg_caller_allowed(&c, "ANYONE", "192.168.1.1"));
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(defaults_match_contract),
    cmocka_unit_test(shipped_file_equals_defaults),
    cmocka_unit_test(json_errors),
    cmocka_unit_test(flags_override_file),
    cmocka_unit_test(allow_list_v6_names),
    cmocka_unit_test(empty_allow_list_allows_everyone),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
