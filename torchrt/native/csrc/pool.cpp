// The library's infrastructure: the per-thread error message of the C ABI, the thread pool, and
// the build's identity (version and source hash).
//
// The pool keeps persistent workers that sleep on a condition variable (no spinning, so torch's
// own OpenMP threads keep the cores between calls); the calling thread takes part. One job at a
// time; a concurrent caller runs its job inline. After fork() the child forgets the pool (its
// workers did not survive) and starts a fresh one on first use.

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <new>
#include <thread>
#include <vector>

#include <pthread.h>

#include "shared.h"

#ifndef TRT_SOURCE_HASH
#define TRT_SOURCE_HASH "unknown"
#endif

namespace {

constexpr int kAbiVersion = 6;

thread_local std::string t_error;

class Pool {
 public:
  explicit Pool(int workers) {
    threads_.reserve(static_cast<size_t>(workers));
    try {
      for (int i = 0; i < workers; ++i) threads_.emplace_back([this, i] { loop(i); });
    } catch (...) {
      shutdown();
      throw;
    }
  }
  ~Pool() { shutdown(); }
  int size() const { return static_cast<int>(threads_.size()); }

  // Runs fn(chunk) for chunk in [0, chunks) on `helpers` workers plus the caller; rethrows the
  // first exception any of them raised.
  void run(int64_t chunks, int helpers, const std::function<void(int64_t)>& fn) {
    helpers = std::min(helpers, size());
    {
      std::lock_guard<std::mutex> lk(m_);
      job_ = &fn;
      chunks_ = chunks;
      next_.store(0);
      error_ = nullptr;
      wanted_ = helpers;
      running_ = helpers;
      ++generation_;
    }
    cv_work_.notify_all();
    work(fn);
    std::unique_lock<std::mutex> lk(m_);
    cv_done_.wait(lk, [this] { return running_ == 0; });
    job_ = nullptr;
    if (error_) std::rethrow_exception(error_);
  }

 private:
  void work(const std::function<void(int64_t)>& fn) {
    for (;;) {
      const int64_t c = next_.fetch_add(1);
      if (c >= chunks_) return;
      try {
        fn(c);
      } catch (...) {
        std::lock_guard<std::mutex> lk(m_);
        if (!error_) error_ = std::current_exception();
        next_.store(chunks_);  // no further chunks start
        return;
      }
    }
  }
  void loop(int index) {
    uint64_t seen = 0;
    for (;;) {
      std::unique_lock<std::mutex> lk(m_);
      cv_work_.wait(lk, [&] { return stop_ || (generation_ != seen && index < wanted_); });
      if (stop_) return;
      seen = generation_;
      const std::function<void(int64_t)>* job = job_;
      lk.unlock();
      work(*job);
      lk.lock();
      if (--running_ == 0) cv_done_.notify_all();
    }
  }
  void shutdown() {
    {
      std::lock_guard<std::mutex> lk(m_);
      stop_ = true;
    }
    cv_work_.notify_all();
    for (auto& t : threads_)
      if (t.joinable()) t.join();
    threads_.clear();
  }

  std::vector<std::thread> threads_;
  std::mutex m_;
  std::condition_variable cv_work_, cv_done_;
  const std::function<void(int64_t)>* job_ = nullptr;
  std::atomic<int64_t> next_{0};
  int64_t chunks_ = 0;
  int wanted_ = 0;
  int running_ = 0;
  uint64_t generation_ = 0;
  bool stop_ = false;
  std::exception_ptr error_;
};

Pool* g_pool = nullptr;
std::mutex g_pool_mutex;  // guards g_pool creation
std::mutex g_call_mutex;  // one pooled job at a time

void after_fork_in_child() {
  g_pool = nullptr;  // leaked on purpose: its threads do not exist in the child
  new (&g_pool_mutex) std::mutex();
  new (&g_call_mutex) std::mutex();
}

struct ForkHook {
  ForkHook() { pthread_atfork(nullptr, nullptr, after_fork_in_child); }
} g_fork_hook;

}  // namespace

namespace trt {

void set_error(const std::string& message) { t_error = message; }

void parallel_for(int64_t chunks, int threads, const std::function<void(int64_t)>& fn) {
  if (threads <= 1 || chunks <= 1) {
    for (int64_t c = 0; c < chunks; ++c) fn(c);
    return;
  }
  std::unique_lock<std::mutex> call(g_call_mutex, std::try_to_lock);
  if (!call.owns_lock()) {
    for (int64_t c = 0; c < chunks; ++c) fn(c);
    return;
  }
  Pool* pool;
  {
    std::lock_guard<std::mutex> lk(g_pool_mutex);
    if (g_pool == nullptr || g_pool->size() < threads - 1) {
      delete g_pool;
      g_pool = nullptr;
      g_pool = new Pool(threads - 1);  // std::system_error when threads cannot be made: reported, not fatal
    }
    pool = g_pool;
  }
  pool->run(chunks, threads - 1, fn);
}

}  // namespace trt

TRT_API int trt_version() { return kAbiVersion; }

// The hash of the source and flags this library was built from (torchrt.native.build.source_hash).
TRT_API const char* trt_source_hash() { return TRT_SOURCE_HASH; }

// The message of the calling thread's last failed call ("" when none failed).
TRT_API const char* trt_last_error() { return t_error.c_str(); }

// A call that fails on purpose, so that the tests can check the error path end to end.
TRT_API int trt_fail_for_test(int code) {
  TRT_GUARD({
    if (code == 1) throw std::invalid_argument("trt_fail_for_test: invalid argument on purpose");
    if (code == 2) throw std::bad_alloc();
    if (code == 3) {
      trt::parallel_for(8, 2, [](int64_t c) {
        if (c == 5) throw std::runtime_error("trt_fail_for_test: chunk 5 failed on a pool thread");
      });
    }
  })
}
