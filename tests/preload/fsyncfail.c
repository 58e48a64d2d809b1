/* fsyncfail: fault injection for the ingest tests, loaded into tetrapacsd with LD_PRELOAD. While
 * the file named by the environment variable TP_FAULT_CTL holds a rule, fsync(2) and fdatasync(2)
 * of a matching descriptor fail with EIO without syncing anything, as a disk that reports a
 * write-back error would make them fail; every other call, and every call while the file is
 * absent or empty, goes to the C library. The test writes and removes the rule while the
 * server runs.
 *
 * Rule: one line "KIND SUBSTRING [THREAD]": KIND is `file` (regular files) or `dir` (directories),
 * the descriptor's path (/proc/self/fd) must contain SUBSTRING, and with THREAD the calling
 * thread's name (PR_GET_NAME) must be THREAD (the index's WAL syncers are "tp-walsync", so a
 * test can fail their flushes and not SQLite's own syncs of the same file). Each failure is
 * counted: a line is appended to TP_FAULT_CTL.hits (the call, the path, the calling thread's
 * name), so that a test can tell a failure that was injected from one that was not.
 *
 * SQLite (libsqlite3.so) and the server call fsync and fdatasync through the dynamic linker, so
 * both are reached. Not for production: a test tool only. */
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <unistd.h>

typedef int (*sync_fn)(int);

/* 1 if fd matches the rule in TP_FAULT_CTL (read at each call: the test changes it at run time). */
/* the calling thread's name (PR_GET_NAME), "?" if it cannot be had */
static void thread_name(char name[17])
{
  if (prctl(PR_GET_NAME, name, 0, 0, 0) != 0) snprintf(name, 17, "?");
}

static int should_fail(int fd, char *path, size_t n)
{
  const char *ctl = getenv("TP_FAULT_CTL");
  if (!ctl) return 0;
  int c = open(ctl, O_RDONLY | O_CLOEXEC);
  if (c < 0) return 0;
  char rule[512];
  ssize_t k = read(c, rule, sizeof rule - 1);
  close(c);
  if (k <= 0) return 0;
  rule[k] = 0;
  rule[strcspn(rule, "\n")] = 0;
  char *sub = strchr(rule, ' ');
  if (!sub || !sub[1]) return 0;
  *sub++ = 0;
  char *thread = strchr(sub, ' ');
  if (thread) {
    char name[17];
    *thread++ = 0;
    thread_name(name);
    if (strcmp(name, thread) != 0) return 0;
  }
  struct stat st;
  if (fstat(fd, &st) != 0) return 0;
  if (strcmp(rule, "file") == 0 ? !S_ISREG(st.st_mode) : strcmp(rule, "dir") == 0 ? !S_ISDIR(st.st_mode) : 1) return 0;
  char self[64];
  snprintf(self, sizeof self, "/proc/self/fd/%d", fd);
  ssize_t m = readlink(self, path, n - 1);
  if (m <= 0) return 0;
  path[m] = 0;
  return strstr(path, sub) != NULL;
}

static void count_hit(const char *fn, const char *path)
{
  char hits[600];
  snprintf(hits, sizeof hits, "%s.hits", getenv("TP_FAULT_CTL"));
  int h = open(hits, O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (h < 0) return;
  char line[4200], name[17];
  thread_name(name);
  int len = snprintf(line, sizeof line, "%s %s %s\n", fn, path, name);
  if (len > 0 && write(h, line, (size_t)len) < 0) { /* the count is best effort */ }
  close(h);
}

static int intercept(const char *fn, int fd)
{
  sync_fn real = (sync_fn)dlsym(RTLD_NEXT, fn);
  char path[4096];
  int saved = errno;
  if (should_fail(fd, path, sizeof path)) {
    count_hit(fn, path);
    errno = EIO;
    return -1;
  }
  errno = saved;
  if (!real) {
    errno = ENOSYS;
    return -1;
  }
  return real(fd);
}

int fsync(int fd) { return intercept("fsync", fd); }
int fdatasync(int fd) { return intercept("fdatasync", fd); }
