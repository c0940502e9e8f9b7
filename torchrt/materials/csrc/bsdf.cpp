// The materials' C ABI: MaterialTable.eval_pdf, sample and albedo in the native library
// (torchrt/materials/native.py), lane by lane on torch's threads.
#include "bsdf.h"

#include "shared.h"

using trt::V3;
using trt::load3;
using trt::store3;

namespace {
void check(const TrtMaterials& m, int64_t n, const int64_t* mat) {
  for (int64_t i = 0; i < n; ++i) trt::require(mat[i] >= -1 && mat[i] < m.count, "material id out of range");
}
}  // namespace

// f (n, 3) and pdf (n,) of (wo, wi) in the local frame; uv (n, 2) or null.
TRT_API int trt_bsdf_eval_pdf(const TrtMaterials* materials, int64_t n, const int64_t* mat, const float* wo,
                              const float* wi, const float* uv, float* f, float* pdf, int threads) {
  TRT_GUARD({
    check(*materials, n, mat);
    trt::parallel_lanes(n, threads, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        V3 fv;
        float p;
        trt::bsdf::eval_pdf(*materials, mat[i], load3(wo + 3 * i), load3(wi + 3 * i), uv ? uv[2 * i] : 0.0f,
                            uv ? uv[2 * i + 1] : 0.0f, fv, p);
        store3(f + 3 * i, fv);
        pdf[i] = p;
      }
    });
  })
}

// A sampled direction per lane: wi, weight (n, 3), pdf (n,), valid and delta (n,) bytes.
TRT_API int trt_bsdf_sample(const TrtMaterials* materials, int64_t n, const int64_t* mat, const float* wo,
                            const float* u_lobe, const float* u, const float* uv, float* wi, float* weight, float* pdf,
                            uint8_t* valid, uint8_t* delta, int threads) {
  TRT_GUARD({
    check(*materials, n, mat);
    trt::parallel_lanes(n, threads, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        const trt::bsdf::Sample s = trt::bsdf::sample(*materials, mat[i], load3(wo + 3 * i), u_lobe[i], u[2 * i],
                                                      u[2 * i + 1], uv ? uv[2 * i] : 0.0f, uv ? uv[2 * i + 1] : 0.0f);
        store3(wi + 3 * i, s.wi);
        store3(weight + 3 * i, s.weight);
        pdf[i] = s.pdf;
        valid[i] = s.valid ? 1 : 0;
        delta[i] = s.delta ? 1 : 0;
      }
    });
  })
}

// The G-buffer albedo (n, 3) of materials at uv (null: without textures).
TRT_API int trt_bsdf_albedo(const TrtMaterials* materials, int64_t n, const int64_t* mat, const float* uv,
                            float* out, int threads) {
  TRT_GUARD({
    check(*materials, n, mat);
    trt::parallel_lanes(n, threads, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i)
        store3(out + 3 * i, trt::bsdf::albedo(*materials, mat[i], uv ? uv[2 * i] : 0.0f, uv ? uv[2 * i + 1] : 0.0f,
                                              uv != nullptr));
    });
  })
}
