// The path tracer's kernel: the bounce of torchrt/integrators/path.py, fused, for whole paths.
//
// One call shades a batch of camera rays. The batch is cut into chunks of a few hundred lanes; a
// thread takes a chunk and runs its paths to the end, bounce by bounce, over arrays that stay in
// its cache: the closest hit (trace_batch of rays.cpp), the emission found (MIS-weighted), the
// compaction to the paths that go on, next-event estimation (light samples, the BSDF at them, the
// shadow rays), and BSDF sampling with Russian roulette. Each stage calls the per-lane functions
// that mirror the tensor code (interaction.h, lights.h, bsdf.h, samplers.h), in the order of the
// stages of torchrt/integrators/path_stages.py, so a lane's radiance sums the same terms in the same
// order as the tensor path's; tests/integrators/test_native_path.py holds the two together.
//
// Nothing here replaces a non-finite value: a lane's colour is returned as it summed, and the
// renderer counts and drops non-finite samples in one place (torchrt/rendering/shading.py).

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <vector>

#include "bsdf.h"
#include "interaction.h"
#include "light_bvh.h"
#include "lights.h"
#include "rays.h"
#include "samplers.h"
#include "shared.h"
#include "trt_math.h"

extern "C" {
// torchrt/integrators/native_path.py fills these.
struct TrtPathOptions {
  int32_t max_depth;       // -1: unbounded
  int32_t rr_depth;
  int32_t strategy;        // 0 mis, 1 light, 2 bsdf
  int32_t hide_emitters;
  int32_t hide_specular;
  int32_t regularize;      // the material table holds regularized copies
  int32_t with_uv;         // textured materials: compute uv at hits
  int32_t chunk;           // lanes per work item
  float forward[3];        // the camera's forward axis (view-space depth)
  int32_t camera_dims;     // first sampler dimension of bounce 0
  int32_t bounce_dims;     // dimensions per bounce
};

struct TrtPathOutputs {  // (N, C) float32 arrays; indirect may be null
  float* color;
  float* indirect;
  float* albedo;
  float* normal;
  float* depth;
  float* position;
  float* mesh_id;
  float* emission;
};
}

// Stage timers for profiling builds (-DTRT_PATH_PROFILE): cycles per stage, summed over threads and
// read by trt_path_profile. Off in the normal build (the macros compile to nothing).
#ifdef TRT_PATH_PROFILE
#include <atomic>
#include <x86intrin.h>
namespace {
std::atomic<uint64_t> g_stage_cycles[8];
struct StageTimer {
  int stage;
  uint64_t t0;
  explicit StageTimer(int s) : stage(s), t0(__rdtsc()) {}
  ~StageTimer() { g_stage_cycles[stage] += __rdtsc() - t0; }
};
}  // namespace
#define TRT_STAGE(k) StageTimer trt_stage_timer_##k(k)
TRT_API int trt_path_profile(double* out, int reset) {
  for (int k = 0; k < 8; ++k) {
    out[k] = static_cast<double>(g_stage_cycles[k].load());
    if (reset) g_stage_cycles[k] = 0;
  }
  return 0;
}
#else
#define TRT_STAGE(k)
#endif

namespace {

using trt::V3;
using trt::load3;
using trt::store3;

constexpr float kFloatScale = 1.0f / 65536.0f;
constexpr float kOriginBound = 1.0f / 32.0f;

// geometry/offset.py offset_ray_origin (Waechter and Binder 2019): ulps along the normal
inline float offset_coord(float p, float n) {
  const int32_t of = static_cast<int32_t>(256.0f * n);
  const int32_t bits = trt::float_bits(p);
  const float shifted = trt::bits_float(p < 0.0f ? bits - of : bits + of);
  return std::fabs(p) < kOriginBound ? p + kFloatScale * n : shifted;
}
inline V3 offset_origin(V3 p, V3 n) { return V3{offset_coord(p.x, n.x), offset_coord(p.y, n.y), offset_coord(p.z, n.z)}; }
inline V3 face_forward(V3 n, V3 w) { return trt::dot(n, w) < 0.0f ? -n : n; }

// path_stages.py power_heuristic, with pbrt-v4's answer 1 where a^2 overflows
inline float power_heuristic(float a, float b) {
  const float a2 = a * a, b2 = b * b;
  const float w = a2 + b2 > 0.0f ? a2 / trt::clamp_min(a2 + b2, 0.0f) : 0.0f;
  return a2 == INFINITY ? 1.0f : w;  // a select, not a branch: the loops that call it vectorize
}

inline float max3_nan(V3 v) {  // torch.amax: NaN propagates
  if (v.x != v.x || v.y != v.y || v.z != v.z) return NAN;
  return std::max(std::max(v.x, v.y), v.z);
}

struct Scene {
  const TrtAccel* accel;
  const TrtGeometry* geometry;
  const TrtMaterials* materials;
  const TrtLights* lights;
  const TrtSampler* sampler;
  const TrtPathOptions* options;
};

// The live paths of one chunk, structure of arrays, compacted in place after every stage that ends
// paths (path_state.py PathState).
struct Paths {
  explicit Paths(int64_t cap)
      : lane(cap), pixel(cap), index(cap), o(3 * cap), d(3 * cap), beta(3 * cap), prev_p(3 * cap),
        prev_n(3 * cap), prev_pdf(cap), prev_delta(cap), rough(cap) {}
  std::vector<int64_t> lane, pixel, index;
  std::vector<float> o, d, beta, prev_p, prev_n, prev_pdf;
  std::vector<uint8_t> prev_delta, rough;
  int64_t n = 0;
  void move(int64_t from, int64_t to) {
    lane[to] = lane[from], pixel[to] = pixel[from], index[to] = index[from];
    for (int k = 0; k < 3; ++k) {
      o[3 * to + k] = o[3 * from + k], d[3 * to + k] = d[3 * from + k], beta[3 * to + k] = beta[3 * from + k];
      prev_p[3 * to + k] = prev_p[3 * from + k], prev_n[3 * to + k] = prev_n[3 * from + k];
    }
    prev_pdf[to] = prev_pdf[from], prev_delta[to] = prev_delta[from], rough[to] = rough[from];
  }
};

// A vertex on a surface (path_state.py Vertex), one per live path after the compaction.
struct Vertices {
  explicit Vertices(int64_t cap) : p(3 * cap), ng(3 * cap), ns(3 * cap), s(3 * cap), t(3 * cap), wo(3 * cap),
                                   uv(2 * cap), u(8 * cap), mat(cap), delta_only(cap) {}
  std::vector<float> p, ng, ns, s, t, wo, uv;
  std::vector<float> u;  // the bounce's sample values (path_state.py BounceSamples): value k of vertex i at k * cap + i
  std::vector<int64_t> mat;
  std::vector<uint8_t> delta_only;
};

// Shadow rays of next-event estimation and what each adds if unoccluded.
struct Shadows {
  explicit Shadows(int64_t cap) : o(3 * cap), d(3 * cap), tmax(cap), value(3 * cap), lane(cap), occ(cap) {}
  std::vector<float> o, d, tmax, value;
  std::vector<int64_t> lane;
  std::vector<uint8_t> occ;
  int64_t n = 0;
};

struct Scratch {
  Scratch(int64_t cap_, int split_)
      : cap(cap_), split(split_), paths(cap_), vert(cap_), shadows(cap_ * std::max(split_, 1)), t(cap_), prim(cap_),
        bary(2 * cap_), keep(cap_), radiance(3 * cap_), indirect(3 * cap_), cut(std::max(split_, 1)),
        slots(std::max(split_, 1)) {}
  int64_t cap;
  int split;
  Paths paths;
  Vertices vert;
  Shadows shadows;
  std::vector<float> t;
  std::vector<int64_t> prim;
  std::vector<float> bary;
  std::vector<uint8_t> keep;
  std::vector<float> radiance, indirect;  // per chunk lane
  trt::lbvh::CutScratch cut;
  std::vector<trt::lights::Sample> slots;
};

const float kZero = 0.0f;
const float kInf = INFINITY;

// One chunk of camera lanes [b, e) to the end of their paths.
void shade_chunk(const Scene& sc, const float* origin, const float* direction, const int64_t* pixel,
                 const int64_t* index, int64_t b, int64_t e, const TrtPathOutputs& out, Scratch& w) {
  const TrtPathOptions& opt = *sc.options;
  const TrtMaterials& mats = *sc.materials;
  const TrtLights& lights = *sc.lights;
  const int64_t n0 = e - b;
  Paths& P = w.paths;
  Vertices& V = w.vert;
  Shadows& S = w.shadows;
  P.n = n0;
  for (int64_t i = 0; i < n0; ++i) {  // path_state.py PathState.camera
    P.lane[i] = i, P.pixel[i] = pixel[b + i], P.index[i] = index[b + i];
    for (int k = 0; k < 3; ++k) {
      P.o[3 * i + k] = origin[3 * (b + i) + k], P.d[3 * i + k] = direction[3 * (b + i) + k];
      P.beta[3 * i + k] = 1.0f, P.prev_p[3 * i + k] = origin[3 * (b + i) + k], P.prev_n[3 * i + k] = 0.0f;
    }
    P.prev_pdf[i] = 0.0f, P.prev_delta[i] = 1, P.rough[i] = 0;
  }
  std::fill(w.radiance.begin(), w.radiance.begin() + 3 * n0, 0.0f);
  std::fill(w.indirect.begin(), w.indirect.begin() + 3 * n0, 0.0f);
  const bool use_light = (opt.strategy == 0 || opt.strategy == 1) && lights.count > 0;
  const bool with_bsdf_pdf = opt.strategy == 0;
  for (int depth = 0; P.n > 0; ++depth) {
    const int dim = opt.camera_dims + depth * opt.bounce_dims;
    // ---- trace (path_stages.trace)
    {
    TRT_STAGE(0);
    trt::rays::trace_batch(*sc.accel, P.o.data(), P.d.data(), &kZero, 0, &kInf, 0, P.n, false, w.t.data(),
                           w.prim.data(), w.bary.data(), nullptr);
    }
    // ---- emission (path_stages.emission) and the compaction to surface vertices (surface_vertex)
    int64_t live = 0;
    {
    TRT_STAGE(1);
    for (int64_t i = 0; i < P.n; ++i) {
      const V3 o = load3(&P.o[3 * i]), d = load3(&P.d[3 * i]);
      const trt::scene::Interaction si =
          trt::scene::interaction(*sc.geometry, o, d, w.t[i], w.prim[i], w.bary[2 * i], w.bary[2 * i + 1],
                                  opt.with_uv != 0);
      const V3 prev_p = load3(&P.prev_p[3 * i]), prev_n = load3(&P.prev_n[3 * i]);
      V3 le;
      float pdf_l;
      if (si.valid) {
        trt::lights::hit_emission(lights, w.prim[i], si.p, si.n, d, prev_p, prev_n, le, pdf_l, w.cut);
      } else {
        trt::lights::escape_emission(lights, d, prev_p, prev_n, le, pdf_l, w.cut);
      }
      const bool counted = opt.strategy == 1 ? P.prev_delta[i] != 0 : true;
      const float weight = opt.strategy == 0 ? (P.prev_delta[i] ? 1.0f : power_heuristic(P.prev_pdf[i], pdf_l)) : 1.0f;
      V3 contrib = (load3(&P.beta[3 * i]) * le) * (weight * (counted ? 1.0f : 0.0f));
      const int64_t lane = P.lane[i];
      if (depth == 0) {
        const int64_t g = b + lane;  // path_stages.gbuffer
        const int64_t mat = trt::bsdf::material_of(mats, si.shape);
        store3(out.albedo + 3 * g, trt::bsdf::albedo(mats, mat, si.u, si.v, opt.with_uv != 0));
        const V3 nrm = trt::dot(si.ns, d) > 0.0f ? -si.ns : si.ns;
        store3(out.normal + 3 * g, si.valid ? nrm : V3{0.0f, 0.0f, 0.0f});
        out.depth[g] = si.valid ? trt::dot(si.p - load3(origin + 3 * g), load3(opt.forward)) : INFINITY;
        store3(out.position + 3 * g, si.p);
        out.mesh_id[g] = static_cast<float>(si.shape);
        const V3 em = opt.hide_emitters ? V3{0.0f, 0.0f, 0.0f} : le;
        auto clean = [](float x) { return (x != x || x == INFINITY) ? 0.0f : x; };
        store3(out.emission + 3 * g, V3{clean(em.x), clean(em.y), clean(em.z)});
        if (opt.hide_emitters) contrib = V3{0.0f, 0.0f, 0.0f};
      } else if (opt.hide_specular && !P.rough[i]) {
        contrib = V3{0.0f, 0.0f, 0.0f};
      }
      float* rad = &w.radiance[3 * lane];
      rad[0] += contrib.x, rad[1] += contrib.y, rad[2] += contrib.z;
      if (depth >= 2) {
        float* ind = &w.indirect[3 * lane];
        ind[0] += contrib.x, ind[1] += contrib.y, ind[2] += contrib.z;
      }
      const bool alive = si.valid && (opt.max_depth < 0 || depth + 1 < opt.max_depth);
      if (!alive) continue;
      // surface_vertex: the local frame about the shading normal, wo back along the ray
      P.move(i, live);
      int64_t mat = trt::bsdf::material_of(mats, si.shape);
      if (opt.regularize) mat = trt::bsdf::regularized(mats, mat, P.rough[live] != 0);
      V3 s, t;
      trt::lights::basis(si.ns, s, t);
      const V3 back = -d;
      store3(&V.p[3 * live], si.p);
      store3(&V.ng[3 * live], si.n);
      store3(&V.ns[3 * live], si.ns);
      store3(&V.s[3 * live], s);
      store3(&V.t[3 * live], t);
      store3(&V.wo[3 * live], V3{trt::dot(back, s), trt::dot(back, t), trt::dot(back, si.ns)});
      V.uv[2 * live] = si.u, V.uv[2 * live + 1] = si.v;
      V.mat[live] = mat;
      V.delta_only[live] = trt::bsdf::delta_only(mats, mat) ? 1 : 0;
      ++live;
    }
    }
    {
      TRT_STAGE(2);
      trt::samplers::pairs_soa(*sc.sampler, P.pixel.data(), P.index.data(), live, dim, 4, V.u.data(), w.cap);
    }
    P.n = live;
    if (live == 0) break;
    // ---- next-event estimation (path_stages.next_event)
    S.n = 0;
    if (use_light) {
      {
      TRT_STAGE(3);
      const int64_t cap = w.cap;
      for (int64_t i = 0; i < P.n; ++i) {
        const float u_sel = V.u[i], u0 = V.u[2 * cap + i], u1 = V.u[3 * cap + i];
        const V3 p = load3(&V.p[3 * i]), ns = load3(&V.ns[3 * i]), ng = load3(&V.ng[3 * i]);
        const V3 s = load3(&V.s[3 * i]), t = load3(&V.t[3 * i]), wo = load3(&V.wo[3 * i]);
        const int count = trt::lights::sample_li_split(lights, p, ns, u_sel, u0, u1, w.slots.data(), w.cut);
        for (int j = 0; j < count; ++j) {
          const trt::lights::Sample& ls = w.slots[j];
          const V3 wl{trt::dot(ls.wi, s), trt::dot(ls.wi, t), trt::dot(ls.wi, ns)};
          V3 f;
          float pdf_b;
          trt::bsdf::eval_pdf(mats, V.mat[i], wo, wl, V.uv[2 * i], V.uv[2 * i + 1], f, pdf_b);
          if (!with_bsdf_pdf) pdf_b = 0.0f;
          const bool ok = ls.valid && !V.delta_only[i] && (f.x > 0.0f || f.y > 0.0f || f.z > 0.0f);
          if (!ok) continue;
          const float w_l = ls.delta ? 1.0f : power_heuristic(ls.pdf, pdf_b);
          const V3 contrib = ((load3(&P.beta[3 * i]) * f) * ls.radiance) * (w_l / trt::clamp_min(ls.pdf, 1e-30f));
          const int64_t k = S.n++;
          V3 so, sd;
          float tmax;
          if (ls.finite) {  // geometry/offset.py spawn_rays_to
            so = offset_origin(p, face_forward(ng, ls.point - p));
            sd = ls.point - so;
            tmax = 1.0f - 1e-4f;
          } else {  // spawn_rays
            so = offset_origin(p, face_forward(ng, ls.wi));
            sd = ls.wi;
            tmax = INFINITY;
          }
          store3(&S.o[3 * k], so);
          store3(&S.d[3 * k], sd);
          S.tmax[k] = tmax;
          store3(&S.value[3 * k], contrib);
          S.lane[k] = P.lane[i];
        }
      }
      }
      if (S.n) {
        {
        TRT_STAGE(4);
        trt::rays::trace_batch(*sc.accel, S.o.data(), S.d.data(), &kZero, 0, S.tmax.data(), 1, S.n, true, nullptr,
                               nullptr, nullptr, S.occ.data());
        }
        TRT_STAGE(5);
        for (int64_t k = 0; k < S.n; ++k) {
          const float vis = S.occ[k] ? 0.0f : 1.0f;
          const float* v = &S.value[3 * k];
          float* rad = &w.radiance[3 * S.lane[k]];
          const float a = v[0] * vis, c = v[1] * vis, dd = v[2] * vis;
          rad[0] += a, rad[1] += c, rad[2] += dd;
          if (depth >= 1) {
            float* ind = &w.indirect[3 * S.lane[k]];
            ind[0] += a, ind[1] += c, ind[2] += dd;
          }
        }
      }
    }
    // ---- BSDF sampling, Russian roulette and the next rays (path_stages.scatter)
    const bool roulette = depth + 1 >= opt.rr_depth;
    live = 0;
    TRT_STAGE(6);
    const int64_t cap = w.cap;
    for (int64_t i = 0; i < P.n; ++i) {
      const float u_rr = V.u[6 * cap + i];
      const V3 wo = load3(&V.wo[3 * i]);
      const trt::bsdf::Sample bs = trt::bsdf::sample(mats, V.mat[i], wo, V.u[cap + i], V.u[4 * cap + i],
                                                     V.u[5 * cap + i], V.uv[2 * i], V.uv[2 * i + 1]);
      V3 beta = load3(&P.beta[3 * i]) * bs.weight;
      const V3 s = load3(&V.s[3 * i]), t = load3(&V.t[3 * i]), ns = load3(&V.ns[3 * i]);
      const V3 wi = (bs.wi.x * s + bs.wi.y * t) + bs.wi.z * ns;
      bool go = bs.valid && (beta.x > 0.0f || beta.y > 0.0f || beta.z > 0.0f);
      const float pdf = bs.pdf;
      const bool delta = bs.delta;
      if (roulette) {
        const float q = trt::clamp_max(max3_nan(beta), 0.95f);
        const bool survive = u_rr < q;
        beta = beta / trt::clamp_min(q, 1e-30f);
        go = go && survive;
      }
      if (!go) continue;
      const V3 p = load3(&V.p[3 * i]), ng = load3(&V.ng[3 * i]);
      P.move(i, live);
      store3(&P.beta[3 * live], beta);
      P.rough[live] = P.rough[live] || !delta;
      store3(&P.o[3 * live], offset_origin(p, face_forward(ng, wi)));
      store3(&P.d[3 * live], wi);
      store3(&P.prev_p[3 * live], p);
      store3(&P.prev_n[3 * live], ns);
      P.prev_pdf[live] = pdf;
      P.prev_delta[live] = delta ? 1 : 0;
      ++live;
    }
    P.n = live;
  }
  for (int64_t i = 0; i < n0; ++i) {
    for (int k = 0; k < 3; ++k) out.color[3 * (b + i) + k] = w.radiance[3 * i + k];
    if (out.indirect != nullptr)
      for (int k = 0; k < 3; ++k) out.indirect[3 * (b + i) + k] = w.indirect[3 * i + k];
  }
}

}  // namespace

// Radiance and first-hit G-buffer of n camera rays (path.py shade_path): outputs (n, C).
TRT_API int trt_path_trace(const TrtAccel* accel, const TrtGeometry* geometry, const TrtMaterials* materials,
                           const TrtLights* lights, const TrtSampler* sampler, const TrtPathOptions* options,
                           const float* origin, const float* direction, const int64_t* pixel, const int64_t* index,
                           int64_t n, const TrtPathOutputs* outputs, int threads) {
  TRT_GUARD({
    trt::require(options->chunk >= 1 && options->chunk <= (1 << 20), "trt_path_trace: chunk out of range");
    trt::require(lights->split_lights >= 1 && lights->split_lights <= 64, "trt_path_trace: split_lights out of range");
    const Scene sc{accel, geometry, materials, lights, sampler, options};
    const int64_t chunk = options->chunk;
    const int64_t chunks = (n + chunk - 1) / chunk;
    const int split = lights->split_lights;
    trt::parallel_for(chunks, chunks > 1 ? threads : 1, [&](int64_t c) {
      thread_local std::unique_ptr<Scratch> scratch;  // one per thread, kept between chunks and calls
      if (!scratch || scratch->cap < chunk || scratch->split < split) scratch.reset(new Scratch(chunk, split));
      const int64_t b = c * chunk, e = std::min(n, b + chunk);
      shade_chunk(sc, origin, direction, pixel, index, b, e, *outputs, *scratch);
    });
  })
}
