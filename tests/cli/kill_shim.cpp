// LD_PRELOAD shim for tests/cli/test_cli_kill.cpp: SIGKILLs the process just
// before its N-th file-system namespace operation (rename, unlink, remove,
// rmdir, mkdir and their *at forms), so a test can kill a writer between any
// two steps of a multi-file write, at a chosen, reproducible point.
//   PLIES_KILL_AT=N      raise SIGKILL before operation N (1-based; 0 or unset: never)
//   PLIES_KILL_AFTER=S   count operations only from the first one whose "op path [path2]"
//                        contains S (that one is operation 1) ...
//   PLIES_KILL_UNLESS=U  ... and does not contain U
//   PLIES_KILL_LOG=F     append "COUNTED op path [path2]" for every operation to F
//                        (COUNTED: its number as PLIES_KILL_AT counts, or - before the start)
// The kill is a real SIGKILL: no handler, no destructor, no stdio flush runs.
#include <dlfcn.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>

namespace {

std::atomic<long> g_ops{0};
std::atomic<bool> g_started{false};

long env_long(const char* name) {
  const char* v = getenv(name);
  return v ? atol(v) : 0;
}

// Counts the operation, logs it, and kills the process if it is the chosen one.
void before(const char* op, const char* a, const char* b = nullptr) {
  char what[4200];
  snprintf(what, sizeof what, "%s %s%s%s", op, a ? a : "", b ? " " : "", b ? b : "");
  if (!g_started.load()) {
    const char* after = getenv("PLIES_KILL_AFTER");
    const char* unless = getenv("PLIES_KILL_UNLESS");
    if (!after || (strstr(what, after) && !(unless && *unless && strstr(what, unless)))) g_started = true;
  }
  const long n = g_started.load() ? g_ops.fetch_add(1) + 1 : 0;
  if (const char* log = getenv("PLIES_KILL_LOG")) {
    char line[4300];
    const int len = n ? snprintf(line, sizeof line, "%ld %s\n", n, what) : snprintf(line, sizeof line, "- %s\n", what);
    // Raw syscalls: the interposed functions must not recurse into themselves.
    const int fd = int(syscall(SYS_open, log, O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644));
    if (fd >= 0) {
      if (len > 0) (void)!syscall(SYS_write, fd, line, size_t(len) < sizeof line ? size_t(len) : sizeof line - 1);
      syscall(SYS_close, fd);
    }
  }
  if (n > 0 && n == env_long("PLIES_KILL_AT")) {
    syscall(SYS_kill, syscall(SYS_getpid), SIGKILL);
    for (;;) pause();
  }
}

template <class F>
F real(const char* name) {
  return reinterpret_cast<F>(dlsym(RTLD_NEXT, name));
}

}  // namespace

extern "C" {

int rename(const char* a, const char* b) {
  before("rename", a, b);
  static auto f = real<int (*)(const char*, const char*)>("rename");
  return f(a, b);
}
int renameat(int da, const char* a, int db, const char* b) {
  before("renameat", a, b);
  static auto f = real<int (*)(int, const char*, int, const char*)>("renameat");
  return f(da, a, db, b);
}
int renameat2(int da, const char* a, int db, const char* b, unsigned flags) {
  before("renameat2", a, b);
  static auto f = real<int (*)(int, const char*, int, const char*, unsigned)>("renameat2");
  return f(da, a, db, b, flags);
}
int unlink(const char* a) {
  before("unlink", a);
  static auto f = real<int (*)(const char*)>("unlink");
  return f(a);
}
int unlinkat(int d, const char* a, int flags) {
  before("unlinkat", a);
  static auto f = real<int (*)(int, const char*, int)>("unlinkat");
  return f(d, a, flags);
}
int remove(const char* a) {
  before("remove", a);
  static auto f = real<int (*)(const char*)>("remove");
  return f(a);
}
int rmdir(const char* a) {
  before("rmdir", a);
  static auto f = real<int (*)(const char*)>("rmdir");
  return f(a);
}
int mkdir(const char* a, mode_t m) {
  before("mkdir", a);
  static auto f = real<int (*)(const char*, mode_t)>("mkdir");
  return f(a, m);
}
int mkdirat(int d, const char* a, mode_t m) {
  before("mkdirat", a);
  static auto f = real<int (*)(int, const char*, mode_t)>("mkdirat");
  return f(d, a, m);
}

}  // extern "C"
