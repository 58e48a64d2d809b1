/* cmd_mesh: placeholder until its module lands; the owner replaces this file. */
#include <stdio.h>
#include "cmd.h"
#include "tp_err.h"
int cmd_mesh(int argc, char **argv) { (void)argc; (void)argv; fprintf(stderr, "tetrapacs-worker mesh: not built yet\n"); return tp_err_exit(TP_ENOTSUP); }
int cmd_meshinfo(int argc, char **argv) { (void)argc; (void)argv; fprintf(stderr, "tetrapacs-worker meshinfo: not built yet\n"); return tp_err_exit(TP_ENOTSUP); }
