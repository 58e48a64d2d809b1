/* cmd_segment: placeholder until its module lands; the owner replaces this file. */
#include <stdio.h>
#include "cmd.h"
#include "tp_err.h"
int cmd_segment(int argc, char **argv) { (void)argc; (void)argv; fprintf(stderr, "tetrapacs-worker segment: not built yet\n"); return tp_err_exit(TP_ENOTSUP); }
int cmd_aom(int argc, char **argv) { (void)argc; (void)argv; fprintf(stderr, "tetrapacs-worker aom: not built yet\n"); return tp_err_exit(TP_ENOTSUP); }
