// The thread pool of the native kernels (defined in rays.cpp), for the other sources of the library.
#pragma once

#include <cstdint>
#include <functional>

namespace trt {

// Runs fn over [0, chunks) with up to `threads` threads in total (the calling thread takes part);
// inline when threads <= 1, when there is one chunk, or while another caller holds the pool.
void parallel_for(int64_t chunks, int threads, const std::function<void(int64_t)>& fn);

}  // namespace trt
