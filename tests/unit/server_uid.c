/* Unit tests for server/uid.c: the UID rule that keeps file names inside the data directory. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>
#include <cmocka.h>

#include "uid.h"
#include "tp_err.h"

static void valid_uids(void **state)
{
  (void)state;
  assert_int_equal(uid_check("1.2.840.10008.5.1.4.1.1.2"), 0);
  assert_int_equal(uid_check("1"), 0);
  assert_int_equal(uid_check("1.2.826.0.1.3680043.10.1001.1.2.1"), 0);
  assert_int_equal(uid_check("1.02.3"), 0);  /* leading zero tolerated by the contract */
  char max[65];
  memset(max, '1', 64);
  max[64] = 0;
  assert_int_equal(uid_check(max), 0);
  assert_true(uid_valid("2.25.123456789"));
}

static void missing_uids(void **state)
{
  (void)state;
  assert_int_equal(uid_check(NULL), TP_EMISSING);
  assert_int_equal(uid_check(""), TP_EMISSING);
  assert_string_equal(uid_reason(""), "empty");
}

static void invalid_uids(void **state)
{
  (void)state;
  const char *bad[] = {"../../../../tmp/pwned", "1.2/3", "/1.2", "1..2", ".1.2", "1.2.", ".", "..",
                       "1.2.a", "1.2 3", "1.2\\3", "1.2\n", "1-2"};
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    assert_int_equal(uid_check(bad[i]), TP_EUID);
    assert_false(uid_valid(bad[i]));
  }
  char longer[66];
  memset(longer, '1', 65);
  longer[65] = 0;
  assert_int_equal(uid_check(longer), TP_EUID);
  assert_string_equal(uid_reason(longer), "longer than 64 characters");
  assert_string_equal(uid_reason("../x"), "not only digits and dots");
  assert_string_equal(uid_reason("1..2"), "empty component");
  assert_string_equal(uid_reason(".1"), "starts or ends with a dot");
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(valid_uids),
    cmocka_unit_test(missing_uids),
    cmocka_unit_test(invalid_uids),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
