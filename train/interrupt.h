// SIGINT / SIGTERM during training (Ctrl-C, cluster preemption): the handler only sets a
// flag; the trainer finishes the step in progress, checkpoints and returns. A second
// signal while the first is pending terminates at once with the default action.
#pragma once

namespace ms::train {

class InterruptGuard {
 public:
  InterruptGuard();   // installs the handlers and clears the flag
  ~InterruptGuard();  // restores the previous handlers
  InterruptGuard(const InterruptGuard&) = delete;
  InterruptGuard& operator=(const InterruptGuard&) = delete;

  bool requested() const;
  int signal_number() const;  // 0 when none arrived
};

}  // namespace ms::train
