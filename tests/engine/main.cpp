#include <gtest/gtest.h>

#include <Kokkos_Core.hpp>

#include <execinfo.h>
#include <unistd.h>
#include <csignal>
#include <cstdlib>

namespace {
// A crash (heap corruption, a bad access) prints where it happened: binary(+offset) frames
// that addr2line resolves against the unstripped build.
extern "C" void print_backtrace(int sig) {
  void* frames[64];
  const int n = backtrace(frames, 64);
  const char msg[] = "\nfatal signal; backtrace:\n";
  (void)!write(2, msg, sizeof msg - 1);
  backtrace_symbols_fd(frames, n, 2);
  std::signal(sig, SIG_DFL);
  std::raise(sig);
}
}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  std::signal(SIGABRT, print_backtrace);
  std::signal(SIGSEGV, print_backtrace);
  Kokkos::ScopeGuard kokkos(argc, argv);
  return RUN_ALL_TESTS();
}
