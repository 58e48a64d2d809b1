/* schema: schema.sql embedded with the assembler's .incbin (the build runs from the project
 * root, where schema.sql lives; the Makefile names it as a dependency of this object). One
 * source of truth: no copy of the SQL in C. */
#include "schema.h"

#include <stdlib.h>
#include <string.h>

__asm__(".section .rodata\n"
        ".global tp_schema_sql_start\n"
        ".type tp_schema_sql_start, @object\n"
        "tp_schema_sql_start:\n"
        ".incbin \"schema.sql\"\n"
        ".byte 0\n"
        ".previous\n");

extern const char tp_schema_sql_start[];

const char *schema_sql(void) { return tp_schema_sql_start; }

int schema_version(void)
{
  const char *key = "PRAGMA user_version";
  const char *p = schema_sql(), *last = NULL;
  while ((p = strstr(p, key))) { last = p; p += strlen(key); }
  if (!last) return 0;
  last += strlen(key);
  while (*last == ' ' || *last == '=') last++;
  return atoi(last);
}
