#include "tools/progress.h"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <memory>

namespace meshpipe {

namespace {
std::atomic<int> g_interrupts{0};

void on_sigint(int) {
  if (g_interrupts.fetch_add(1) >= 1) {
    std::signal(SIGINT, SIG_DFL);
    std::raise(SIGINT);
  }
}
}  // namespace

void install_interrupt_handler() {
  std::signal(SIGINT, on_sigint);
}
bool interrupted() {
  return g_interrupts.load() > 0;
}

ProgressFn terminal_progress(const std::string& label) {
  const bool tty = isatty(STDERR_FILENO) != 0;
  struct State {
    std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
    std::chrono::steady_clock::time_point last{};
    int last_pct = -1;
  };
  auto st = std::make_shared<State>();
  return [tty, label, st](double f) {
    if (interrupted()) return false;
    if (!tty) return true;
    const auto now = std::chrono::steady_clock::now();
    const int pct = static_cast<int>(f * 100.0 + 0.5);
    if (pct == st->last_pct || (now - st->last < std::chrono::milliseconds(100) && pct < 100))
      return true;
    st->last = now;
    st->last_pct = pct;
    const int width = 30, fill = static_cast<int>(f * width + 0.5);
    const double secs = std::chrono::duration<double>(now - st->start).count();
    std::fprintf(stderr, "\r%s [%.*s%*s] %3d%% %.1fs", label.c_str(), fill,
                 "==============================", width - fill, "", pct, secs);
    if (pct >= 100) std::fputc('\n', stderr);
    std::fflush(stderr);
    return true;
  };
}

}  // namespace meshpipe
