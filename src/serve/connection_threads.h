// The server's connection threads: each accepted connection gets a thread at once, up
// to `max_threads`, so connections that hold a thread without finishing a request (a
// client sending its headers byte by byte, an event stream) never keep the next request
// waiting while there are threads to spare. Idle threads take the next connection or end
// after `idle` without one; beyond max_threads connections wait in order.
//
// cpp-httplib's ThreadPool is fixed in size: 150 connections sending half a request each
// occupied its 24 threads for their 10 s read timeout, and nothing else was answered.
#pragma once
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>

namespace ms::serve {

class ConnectionThreads {
 public:
  explicit ConnectionThreads(size_t max_threads, std::chrono::milliseconds idle = std::chrono::seconds(5));
  ~ConnectionThreads();  // shutdown()
  ConnectionThreads(const ConnectionThreads&) = delete;
  ConnectionThreads& operator=(const ConnectionThreads&) = delete;

  void run(std::function<void()> task);
  // Waits for every task taken to end; tasks that have not started are run first.
  void shutdown();
  size_t threads() const;  // running now

 private:
  void work();

  const size_t max_threads_;
  const std::chrono::milliseconds idle_;
  mutable std::mutex mutex_;
  std::condition_variable ready_, ended_;
  std::deque<std::function<void()>> waiting_;
  size_t threads_ = 0, idle_threads_ = 0;
  bool stopping_ = false;
};

}  // namespace ms::serve
