#pragma once
/// \file
/// \brief A fixed pool of worker threads for fork-join loops: run(f) calls f(k) for
/// every k in [0, size()) — k = 0 on the calling thread — and returns when all are
/// done. Dispatching allocates nothing (no std::function, no queue).

#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>
#include <vector>

#include "bmpc/core/error.hpp"

namespace bmpc {

/// \brief A fixed pool of threads for fork-join loops (see thread_pool.hpp); not copyable.
class ThreadPool {
 public:
  /// `threads` participants in total: the caller plus threads - 1 workers.
  explicit ThreadPool(int threads = 1) {
    if (threads < 1) throw ConfigError("ThreadPool: at least one thread is needed");
    workers_.reserve(static_cast<std::size_t>(threads - 1));
    for (int k = 1; k < threads; ++k) workers_.emplace_back([this, k] { work(k); });
  }
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;
  ~ThreadPool() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    start_.notify_all();
    for (auto& w : workers_) w.join();
  }

  /// Participants in run(): the caller plus the worker threads.
  int size() const noexcept { return static_cast<int>(workers_.size()) + 1; }

  /// Calls f(k) for k = 0 .. size() - 1 in parallel; f must not throw.
  template <typename F>
  void run(F& f) noexcept {
    if (workers_.empty()) {
      f(0);
      return;
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      call_ = [](void* context, int k) { (*static_cast<F*>(context))(k); };
      context_ = &f;
      remaining_ = static_cast<int>(workers_.size());
      ++generation_;
    }
    start_.notify_all();
    f(0);
    std::unique_lock<std::mutex> lock(mutex_);
    done_.wait(lock, [this] { return remaining_ == 0; });
  }

 private:
  void work(int k) {
    std::uint64_t seen = 0;
    for (;;) {
      std::unique_lock<std::mutex> lock(mutex_);
      start_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      void (*call)(void*, int) = call_;
      void* context = context_;
      lock.unlock();
      call(context, k);
      lock.lock();
      if (--remaining_ == 0) done_.notify_one();
    }
  }

  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable start_, done_;
  void (*call_)(void*, int) = nullptr;
  void* context_ = nullptr;
  std::uint64_t generation_ = 0;
  int remaining_ = 0;
  bool stop_ = false;
};

}  // namespace bmpc
