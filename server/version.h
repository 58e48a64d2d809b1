/* version: the server's version string, reported by --version and GET /api/v1/health. */
#ifndef VERSION_H
#define VERSION_H
#define TP_VERSION "0.1.0"
#endif
