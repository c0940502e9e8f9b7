// What the sources of the native library share: the thread pool (defined in rays.cpp) and the
// sum of three terms in torch's order.
#pragma once

#include <cstdint>
#include <functional>

namespace trt {

// Runs fn over [0, chunks) with up to `threads` threads in total (the calling thread takes part);
// inline when threads <= 1, when there is one chunk, or while another caller holds the pool.
void parallel_for(int64_t chunks, int threads, const std::function<void(int64_t)>& fn);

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
