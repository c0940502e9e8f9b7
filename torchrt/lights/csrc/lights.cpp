// The light set's C ABI: LightSet.sample_li (with splitting), hit_emission, escape_emission and
// selection_pmf in the native library (torchrt/lights/native.py), lane by lane on torch's threads.
#include "lights.h"

#include <memory>

#include "shared.h"

using trt::V3;
using trt::load3;
using trt::store3;

namespace {
void write(const trt::lights::Sample& s, int64_t i, float* wi, float* radiance, float* pdf, uint8_t* delta,
           float* point, float* normal, uint8_t* finite, uint8_t* valid) {
  store3(wi + 3 * i, s.wi);
  store3(radiance + 3 * i, s.radiance);
  pdf[i] = s.pdf;
  delta[i] = s.delta ? 1 : 0;
  store3(point + 3 * i, s.point);
  store3(normal + 3 * i, s.normal);
  finite[i] = s.finite ? 1 : 0;
  valid[i] = s.valid ? 1 : 0;
}
}  // namespace

// Up to split_lights samples per shading point (p, n), slot by slot: row j of lane i at i * m + j,
// count[i] of them occupied (m = split_lights; 1 without splitting).
TRT_API int trt_light_sample(const TrtLights* lights, int64_t n, const float* p, const float* nrm,
                             const float* u_select, const float* u, int32_t* count, float* wi, float* radiance,
                             float* pdf, uint8_t* delta, float* point, float* normal, uint8_t* finite, uint8_t* valid,
                             int threads) {
  TRT_GUARD({
    const TrtLights& L = *lights;
    trt::require(L.split_lights >= 1 && L.split_lights <= 64, "trt_light_sample: split_lights out of range");
    const int m = L.split_lights;
    trt::parallel_lanes(n, threads, [&](int64_t b, int64_t e) {
      trt::lbvh::CutScratch scratch(m);
      std::unique_ptr<trt::lights::Sample[]> slots(new trt::lights::Sample[m]);
      for (int64_t i = b; i < e; ++i) {
        const int c = trt::lights::sample_li_split(L, load3(p + 3 * i), load3(nrm + 3 * i), u_select[i], u[2 * i],
                                                   u[2 * i + 1], slots.get(), scratch);
        count[i] = c;
        for (int j = 0; j < m; ++j) {
          const trt::lights::Sample s = j < c ? slots[j] : trt::lights::Sample{};
          write(s, i * m + j, wi, radiance, pdf, delta, point, normal, finite, valid);
        }
      }
    });
  })
}

// Radiance (n, 3) that hit primitives prim send back along d, and the light-sampling pdf from prev_p.
TRT_API int trt_light_hit_emission(const TrtLights* lights, int64_t n, const int64_t* prim, const float* x,
                                   const float* ng, const float* d, const float* prev_p, const float* prev_n,
                                   float* radiance, float* pdf, int threads) {
  TRT_GUARD({
    const TrtLights& L = *lights;
    trt::parallel_lanes(n, threads, [&](int64_t b, int64_t e) {
      trt::lbvh::CutScratch scratch(L.split_lights);
      for (int64_t i = b; i < e; ++i) {
        V3 r;
        float pd;
        trt::lights::hit_emission(L, prim[i], load3(x + 3 * i), load3(ng + 3 * i), load3(d + 3 * i),
                                  load3(prev_p + 3 * i), load3(prev_n + 3 * i), r, pd, scratch);
        store3(radiance + 3 * i, r);
        pdf[i] = pd;
      }
    });
  })
}

// The environments' radiance (n, 3) along escaping directions d and their light-sampling pdf.
TRT_API int trt_light_escape_emission(const TrtLights* lights, int64_t n, const float* d, const float* prev_p,
                                      const float* prev_n, float* radiance, float* pdf, int threads) {
  TRT_GUARD({
    const TrtLights& L = *lights;
    trt::parallel_lanes(n, threads, [&](int64_t b, int64_t e) {
      trt::lbvh::CutScratch scratch(L.split_lights);
      for (int64_t i = b; i < e; ++i) {
        V3 r;
        float pd;
        trt::lights::escape_emission(L, load3(d + 3 * i), load3(prev_p + 3 * i), load3(prev_n + 3 * i), r, pd,
                                     scratch);
        store3(radiance + 3 * i, r);
        pdf[i] = pd;
      }
    });
  })
}

// The probability (n,) that light sampling at (p, n) chooses light[i] (within its slot when splitting).
TRT_API int trt_light_selection_pmf(const TrtLights* lights, int64_t n, const float* p, const float* nrm,
                                    const int64_t* light, float* pmf, int threads) {
  TRT_GUARD({
    const TrtLights& L = *lights;
    for (int64_t i = 0; i < n; ++i) trt::require(light[i] >= -1 && light[i] < L.count, "light index out of range");
    trt::parallel_lanes(n, threads, [&](int64_t b, int64_t e) {
      trt::lbvh::CutScratch scratch(L.split_lights);
      for (int64_t i = b; i < e; ++i)
        pmf[i] = trt::lights::selection_pmf(L, load3(p + 3 * i), load3(nrm + 3 * i), light[i], scratch);
    });
  })
}
