#include "src/serve/connection_threads.h"

#include <thread>

namespace ms::serve {

ConnectionThreads::ConnectionThreads(size_t max_threads, std::chrono::milliseconds idle)
    : max_threads_(max_threads < 1 ? 1 : max_threads), idle_(idle) {}

ConnectionThreads::~ConnectionThreads() { shutdown(); }

void ConnectionThreads::run(std::function<void()> task) {
  std::unique_lock<std::mutex> lock(mutex_);
  waiting_.push_back(std::move(task));
  if (idle_threads_ >= waiting_.size() || threads_ >= max_threads_) {
    ready_.notify_one();
    return;
  }
  ++threads_;
  lock.unlock();
  std::thread([this] { work(); }).detach();
}

void ConnectionThreads::work() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    if (waiting_.empty()) {
      ++idle_threads_;
      const bool woken = ready_.wait_for(lock, idle_, [&] { return stopping_ || !waiting_.empty(); });
      --idle_threads_;
      if (!woken || waiting_.empty()) break;  // idle too long, or stopping with nothing left
    }
    std::function<void()> task = std::move(waiting_.front());
    waiting_.pop_front();
    lock.unlock();
    task();
    lock.lock();
  }
  --threads_;
  ended_.notify_all();
}

void ConnectionThreads::shutdown() {
  std::unique_lock<std::mutex> lock(mutex_);
  stopping_ = true;
  ready_.notify_all();
  ended_.wait(lock, [&] { return threads_ == 0; });
}

size_t ConnectionThreads::threads() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return threads_;
}

}  // namespace ms::serve
