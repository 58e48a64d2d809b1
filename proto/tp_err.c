/* tp_err: messages, names and exit statuses generated from proto/errors.def. */
#include "tp_err.h"

#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>

struct entry { int code, exit; const char *name, *msg; };

static const struct entry table[] = {
#define X(name, code, exit, msg) {code, exit, "TP_E" #name, msg},
  TP_ERR_MAP(X)
#undef X
};

static const struct entry *find(int code)
{
  for (size_t i = 0; i < sizeof table / sizeof table[0]; i++)
    if (table[i].code == code) return &table[i];
  return NULL;
}

const char *tp_strerror(int code)
{
  const struct entry *e = find(code);
  return code == 0 ? "success" : e ? e->msg : "unknown error";
}

const char *tp_errname(int code)
{
  const struct entry *e = find(code);
  return code == 0 ? "TP_OK" : e ? e->name : "TP_EUNKNOWN";
}

int tp_err_exit(int code)
{
  const struct entry *e = find(code);
  return code == 0 ? 0 : e ? e->exit : 1;
}

int tp_err_from_exit(int status)
{
  if (status == 0) return 0;
  for (size_t i = 0; i < sizeof table / sizeof table[0]; i++)
    if (table[i].exit == status) return table[i].code;
  return TP_EINTERNAL;
}

int tp_fail(char *err, size_t errlen, int code, const char *fmt, ...)
{
  if (err && errlen) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, errlen, fmt, ap);
    va_end(ap);
  }
  return code;
}

int tp_err_retryable(int code)
{
  switch (code) {
  case TP_ENOMEM: case TP_EIO: case TP_ETIMEOUT: case TP_EINTERNAL: case TP_ENOSPC: case TP_EDB:
  case TP_EDBBUSY: case TP_EUNFLUSHED:
    return 1;
  default:
    return find(code) == NULL;
  }
}
