/* version: the project's one version string, reported by tetrapacsd --version, GET
 * /api/v1/health, and each job's start line and report.json (tetrapacs-worker run). */
#ifndef VERSION_H
#define VERSION_H
#define TP_VERSION "0.1.0"
#endif
