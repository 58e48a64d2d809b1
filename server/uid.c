/* uid: DICOM UID validation (see uid.h for the rule and why it keeps paths safe). */
#include "uid.h"

#include "tp_err.h"

#include <string.h>

const char *uid_reason(const char *s)
{
  if (!s || !*s) return "empty";
  size_t n = strlen(s);
  if (n > UID_MAX_LEN) return "longer than 64 characters";
  for (size_t i = 0; i < n; i++)
    if (!((s[i] >= '0' && s[i] <= '9') || s[i] == '.')) return "not only digits and dots";
  if (s[0] == '.' || s[n - 1] == '.') return "starts or ends with a dot";
  if (strstr(s, "..")) return "empty component";
  return "valid";
}

int uid_check(const char *s)
{
  if (!s || !*s) return TP_EMISSING;
  return strcmp(uid_reason(s), "valid") == 0 ? 0 : TP_EUID;
}

int uid_valid(const char *s) { return uid_check(s) == 0; }
