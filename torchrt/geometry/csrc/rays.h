// The ray queries of rays.cpp for callers inside the library (the path tracer's kernel): a batch of
// rays traced on the calling thread, with the same results as trt_trace.
#pragma once

#include <cstdint>

extern "C" {
// A NativeAccel's arrays (torchrt/geometry/native.py), as trt_trace takes them.
struct TrtAccel {
  const void* nodes;
  const float* root_box;
  const float* prims;   // (P, 9) leaf order
  const int64_t* kind;  // (P,) 0 triangle, 1 sphere
  const int64_t* ids;   // (P,) scene primitive id
  int32_t width;
  int32_t root;
  int32_t has_spheres;
  int32_t stack_size;
  int32_t interleave;
  int32_t near_first;
  int64_t num_prims;
};
}

namespace trt {
namespace rays {

// Closest hits (any == false: t, prim id, barycentrics) or occlusion (any == true: occ) of rays
// [0, n) with t in (tmin, tmax); tmin and tmax hold n values, or one (stride 0).
void trace_batch(const TrtAccel& accel, const float* origin, const float* direction, const float* tmin,
                 int64_t tmin_stride, const float* tmax, int64_t tmax_stride, int64_t n, bool any, float* t,
                 int64_t* id, float* uv, uint8_t* occ);

}  // namespace rays
}  // namespace trt
