// The samplers' C ABI: Sampler.get_pairs in the native library (torchrt/sampling/native.py).
#include "samplers.h"

#include "shared.h"

// `count` dimension pairs from `dim` of (pixel[i], index[i]): out (n, 2 count), Sampler.get_pairs's bits.
TRT_API int trt_sampler_pairs(const TrtSampler* sampler, int64_t n, const int64_t* pixel, const int64_t* index,
                              int dim, int count, float* out, int threads) {
  TRT_GUARD({
    trt::require(count >= 1 && count <= 64 && dim >= 0, "trt_sampler_pairs: dim or count out of range");
    trt::require(sampler->kind >= 0 && sampler->kind <= 5, "trt_sampler_pairs: unknown sampler kind");
    trt::require(sampler->kind != 5 || (sampler->width >= 1 && sampler->height >= 1), "trt_sampler_pairs: zsobol needs the image size");
    trt::require(sampler->kind != 1 || (sampler->spp >= 1 && sampler->strat_nx >= 1 && sampler->strat_ny >= 1),
                 "trt_sampler_pairs: stratified needs spp and its grid");
    const TrtSampler& s = *sampler;
    trt::parallel_lanes(n, threads, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) trt::samplers::pairs(s, pixel[i], index[i], dim, count, out + 2 * count * i);
    });
  })
}
