// LD_PRELOAD shim for test_signals: flock() fails as it does on a file system
// that does not lock files (NFS without its lock manager says ENOLCK).
#include <cerrno>

extern "C" int flock(int, int) {
  errno = ENOLCK;
  return -1;
}
