// Camera rays in the native library: PerspectiveCamera.generate_rays and OrthographicCamera.generate_rays
// lane by lane, with the sampler's jitter and lens dimensions (0-3) drawn in the same call.
//
// The arithmetic is the tensor code's, in the same order and in double precision (raster position, camera
// space, world space, normalize), so the float32 rays agree with torchrt/camera/*.py to within a rounding of
// the double results before their cast (tests/camera/test_native_camera.py).
#pragma once

#include <cmath>
#include <cstdint>

#include "samplers.h"
#include "trt_math.h"

extern "C" {
// What camera/native.py packs from a camera (kind 0: perspective, pinhole or thin lens; 1: orthographic).
struct TrtCamera {
  int32_t kind;
  int64_t width;
  double raster_scale[2];   // camera_from_raster()[0, 0], [1, 1]
  double raster_offset[2];  // camera_from_raster()[0, 3], [1, 3]
  double world[12];         // world_from_camera[:3, :4], row-major
  double lens_radius;       // perspective: > 0 is a thin lens
  double focus_distance;
  double near_clip;         // orthographic: the sensor plane's z
};
}

namespace trt {
namespace camera {

struct D3 {
  double x, y, z;
};

// Shirley and Chiu's concentric square-to-disk map (sampling/warps.py square_to_uniform_disk_concentric).
inline void disk_concentric(double u0, double u1, double& x, double& y) {
  const double a = 2.0 * u0 - 1.0, b = 2.0 * u1 - 1.0;
  if (a == 0.0 && b == 0.0) {
    x = 0.0, y = 0.0;
    return;
  }
  const bool first = std::fabs(a) > std::fabs(b);
  const double r = first ? a : b;
  const double quarter = 3.14159265358979323846 / 4.0;
  // not both zero, so the divisor of the chosen branch is not zero
  const double theta = first ? quarter * (b / a) : 2.0 * quarter - quarter * (a / b);
  x = r * trt::cos_d(theta), y = r * trt::sin_d(theta);
}

inline D3 rotate(const double* m, D3 v) {
  return D3{(v.x * m[0] + v.y * m[1]) + v.z * m[2], (v.x * m[4] + v.y * m[5]) + v.z * m[6],
            (v.x * m[8] + v.y * m[9]) + v.z * m[10]};
}

// One lane's ray: origin o[3] and unit direction d[3], float32.
inline void ray(const TrtCamera& c, const TrtSampler& s, int64_t pixel, int64_t index, float* o, float* d) {
  float u[4];
  trt::samplers::pairs(s, pixel, index, 0, 2, u);
  const double px = static_cast<double>(pixel % c.width) + static_cast<double>(u[0]);
  const double py = static_cast<double>(pixel / c.width) + static_cast<double>(u[1]);
  const double* m = c.world;
  const double cx = px * c.raster_scale[0] + c.raster_offset[0], cy = py * c.raster_scale[1] + c.raster_offset[1];
  D3 oc{0.0, 0.0, 0.0}, dc{cx, cy, 1.0};
  if (c.kind == 1) {
    oc = D3{cx, cy, c.near_clip}, dc = D3{m[2], m[6], m[10]};
  } else if (c.lens_radius > 0.0) {
    double lx, ly;
    disk_concentric(static_cast<double>(u[2]), static_cast<double>(u[3]), lx, ly);
    oc = D3{c.lens_radius * lx, c.lens_radius * ly, 0.0};
    dc = D3{dc.x * c.focus_distance - oc.x, dc.y * c.focus_distance - oc.y, dc.z * c.focus_distance - oc.z};
  }
  const D3 ow = rotate(m, oc);
  const D3 dw = c.kind == 1 ? dc : rotate(m, dc);
  const double len = std::sqrt((dw.x * dw.x + dw.y * dw.y) + dw.z * dw.z);
  const double inv = len > 1e-12 ? len : 1e-12;
  o[0] = static_cast<float>(ow.x + m[3]), o[1] = static_cast<float>(ow.y + m[7]), o[2] = static_cast<float>(ow.z + m[11]);
  d[0] = static_cast<float>(dw.x / inv), d[1] = static_cast<float>(dw.y / inv), d[2] = static_cast<float>(dw.z / inv);
}

}  // namespace camera
}  // namespace trt
