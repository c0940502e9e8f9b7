// The surface at a ray hit for one lane: position, geometric and shading normals, shape id and uv,
// as torchrt/scene/interaction.py computes them (tests/scene/test_native_interaction.py holds the two
// together).
#pragma once

#include <cmath>
#include <cstdint>

#include "trt_math.h"

extern "C" {
// torchrt/integrators/native_path.py points this at a scene's ScenePrimitives.
struct TrtGeometry {
  const float* tri;            // (T, 9) vertices
  const float* tri_normals;    // (T, 9) vertex normals
  const uint8_t* tri_has_normals;
  const float* tri_uv;         // (T, 6) or null
  const uint8_t* tri_has_uv;   // (T,) or null
  const uint8_t* tri_polar_uv; // (T,) or null
  const float* sph_center;     // (S, 3)
  const float* sph_radius;     // (S,)
  const float* sph_to_local;   // (S, 9) row-major, or null
  const int64_t* prim_shape;   // (T + S,)
  int64_t num_tri, num_sph;
};
}

namespace trt {
namespace scene {

struct Interaction {
  V3 p{0.0f, 0.0f, 0.0f}, n{0.0f, 0.0f, 0.0f}, ns{0.0f, 0.0f, 0.0f};
  float u = 0.0f, v = 0.0f;
  int64_t shape = -1;
  bool valid = false;
};

constexpr float kTwoPi = 6.28318530717958647692f;
constexpr float kPi = 3.14159265358979323846f;

// scene/interaction.py surface_interaction for one lane (t, prim, b1, b2 as the closest hit gives them)
inline Interaction interaction(const TrtGeometry& g, V3 o, V3 d, float t, int64_t prim, float b1, float b2,
                               bool with_uv) {
  Interaction si;
  if (prim < 0 || prim >= g.num_tri + g.num_sph) return si;
  si.valid = true;
  si.shape = g.prim_shape[prim];
  if (prim < g.num_tri) {
    const float* v = g.tri + 9 * prim;
    const V3 v0 = load3(v), v1 = load3(v + 3), v2 = load3(v + 6);
    const float b0 = 1.0f - b1 - b2;
    si.p = (b0 * v0 + b1 * v1) + b2 * v2;
    si.n = normalize(cross(v1 - v0, v2 - v0));
    if (g.tri_has_normals[prim]) {
      const float* nv = g.tri_normals + 9 * prim;
      si.ns = normalize((b0 * load3(nv) + b1 * load3(nv + 3)) + b2 * load3(nv + 6));
    } else {
      si.ns = si.n;
    }
    if (with_uv) {
      si.u = b1, si.v = b2;
      if (g.tri_uv != nullptr && g.tri_has_uv != nullptr && g.tri_has_uv[prim]) {
        const float* uv = g.tri_uv + 6 * prim;
        float iu = (b0 * uv[0] + b1 * uv[2]) + b2 * uv[4];
        float iv = (b0 * uv[1] + b1 * uv[3]) + b2 * uv[5];
        if (g.tri_polar_uv != nullptr && g.tri_polar_uv[prim]) {  // interaction.py _polar (Mitsuba's disk)
          float pv = atan2_f(iv, iu) / kTwoPi;
          pv = pv < 0.0f ? pv + 1.0f : pv;
          const float r = std::sqrt(iu * iu + iv * iv);
          iu = r, iv = pv;
        }
        si.u = iu, si.v = iv;
      }
    }
    return si;
  }
  const int64_t sid = prim - g.num_tri;
  const V3 c = load3(g.sph_center + 3 * sid);
  const float r = g.sph_radius[sid];
  const float tt = t == INFINITY ? 0.0f : t;  // nan_to_num(posinf=0)
  const V3 p_ray = o + d * tt;
  const V3 n = normalize(p_ray - c);
  si.p = c + n * r;
  si.n = n;
  si.ns = n;
  if (with_uv) {
    V3 local = n;
    if (g.sph_to_local != nullptr) {
      const float* m = g.sph_to_local + 9 * sid;
      float x = 0.0f, y = 0.0f, z = 0.0f;
      x += m[0] * n.x, x += m[1] * n.y, x += m[2] * n.z;
      y += m[3] * n.x, y += m[4] * n.y, y += m[5] * n.z;
      z += m[6] * n.x, z += m[7] * n.y, z += m[8] * n.z;
      local = V3{x, y, z};
    }
    float phi = atan2_f(local.y, local.x);
    phi = phi < 0.0f ? phi + kTwoPi : phi;
    const float theta = acos_f(clamp(local.z, -1.0f, 1.0f));
    si.u = phi / kTwoPi;
    si.v = theta / kPi;
  }
  return si;
}

}  // namespace scene
}  // namespace trt
