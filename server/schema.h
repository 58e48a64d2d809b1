/* schema: the text of the repository's schema.sql, embedded in the binary at build time so
 * that tetrapacsd applies exactly the checked-in schema wherever it runs (systemd, tests). */
#ifndef SCHEMA_H
#define SCHEMA_H

/* NUL-terminated SQL text of schema.sql (static). */
const char *schema_sql(void);
/* The version the text sets with "PRAGMA user_version = N" (0 if none found). */
int schema_version(void);

#endif
