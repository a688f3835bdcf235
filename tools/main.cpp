#include <unistd.h>

#include <cstdlib>

#include "tools/cli.h"

int main(int argc, char** argv) {
  // Large vectors (a halfedge mesh of millions of faces) spend most of their set-up time in
  // page faults: ask glibc's malloc for transparent huge pages, which it only reads from the
  // environment at start-up, by re-executing once with the tunable set.
  // MESHPIPE_NO_HUGEPAGES=1 turns this off; a GLIBC_TUNABLES set by the user is left alone.
  if (!std::getenv("GLIBC_TUNABLES") && !std::getenv("MESHPIPE_NO_HUGEPAGES")) {
    ::setenv("GLIBC_TUNABLES", "glibc.malloc.hugetlb=1", 1);
    ::setenv("MESHPIPE_NO_HUGEPAGES", "1", 1);
    ::execv("/proc/self/exe", argv);
    // If re-executing failed, run as we are.
  }
  return meshpipe::run_cli(argc, argv);
}
