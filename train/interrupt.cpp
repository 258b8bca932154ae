#include "train/interrupt.h"

#include <csignal>

namespace ms::train {

namespace {
volatile std::sig_atomic_t g_pending_signal = 0;
struct sigaction g_previous_int, g_previous_term;

extern "C" void on_stop_signal(int signal_number) {
  if (g_pending_signal != 0) {  // impatient second signal: stop now
    std::signal(signal_number, SIG_DFL);
    std::raise(signal_number);
    return;
  }
  g_pending_signal = signal_number;
}
}  // namespace

InterruptGuard::InterruptGuard() {
  g_pending_signal = 0;
  struct sigaction action {};
  action.sa_handler = on_stop_signal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;  // blocking reads inside a step carry on
  sigaction(SIGINT, &action, &g_previous_int);
  sigaction(SIGTERM, &action, &g_previous_term);
}

InterruptGuard::~InterruptGuard() {
  sigaction(SIGINT, &g_previous_int, nullptr);
  sigaction(SIGTERM, &g_previous_term, nullptr);
}

bool InterruptGuard::requested() const { return g_pending_signal != 0; }
int InterruptGuard::signal_number() const { return g_pending_signal; }

}  // namespace ms::train
