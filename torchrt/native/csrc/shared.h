// What every source of torchrt's native library shares: the C ABI convention with its error
// reporting, the thread pool, and the sum of three terms in torch's order.
//
// Every exported function returns an int status: 0 on success, -1 when a C++ exception was caught
// (its message is then kept per thread and returned by trt_last_error()). No exception crosses the
// extern "C" boundary, where it would call std::terminate and end the Python process;
// torchrt/native/__init__.py turns a non-zero status into a Python exception.
#pragma once

#include <cstdint>
#include <exception>
#include <functional>
#include <stdexcept>
#include <string>
#include <system_error>

#define TRT_API extern "C" __attribute__((visibility("default")))

// The body of an exported function: TRT_GUARD({ ... }) returns 0, or -1 with the error recorded.
#define TRT_GUARD(...)                          \
  try {                                          \
    __VA_ARGS__;                                 \
    return 0;                                    \
  } catch (const std::exception& trt_exc__) {    \
    ::trt::set_error(trt_exc__.what());          \
    return -1;                                   \
  } catch (...) {                                \
    ::trt::set_error("unknown C++ exception");   \
    return -1;                                   \
  }

namespace trt {

// Records the error message of the calling thread's last failed call (see trt_last_error).
void set_error(const std::string& message);

// Runs fn over [0, chunks) with up to `threads` threads in total (the calling thread takes part);
// inline when threads <= 1, when there is one chunk, or while another caller holds the pool. An
// exception thrown by fn on any thread stops the remaining chunks and is rethrown to the caller.
void parallel_for(int64_t chunks, int threads, const std::function<void(int64_t)>& fn);

// fn(begin, end) over [0, count) in chunks of 256 lanes on up to `threads` threads.
inline void parallel_lanes(int64_t count, int threads, const std::function<void(int64_t, int64_t)>& fn) {
  const int64_t chunk = 256;
  const int64_t chunks = (count + chunk - 1) / chunk;
  parallel_for(chunks, count >= 2 * chunk ? threads : 1, [&](int64_t c) {
    fn(c * chunk, count < (c + 1) * chunk ? count : (c + 1) * chunk);
  });
}

// Throws std::invalid_argument naming `what` unless `ok` (the checks that guard every raw pointer
// and size before it is used; the Python wrappers check first, these are the last line).
inline void require(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(what);
}

// torch's sum over a dimension of 3 accumulates from +0 in index order (float or double).
template <typename T>
inline T sum3(T a, T b, T c) {
  T s = 0;
  s += a;
  s += b;
  s += c;
  return s;
}

}  // namespace trt
