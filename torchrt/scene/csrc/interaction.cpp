// The surface interaction's C ABI (torchrt/integrators/native_path.py uses it for the staged path
// and the tests): scene/interaction.py surface_interaction in the native library.
#include "interaction.h"

#include "shared.h"

using trt::V3;
using trt::load3;
using trt::store3;

// Positions, normals, shape ids, uv and validity (n,) at closest hits (t, prim, bary) of rays (o, d).
TRT_API int trt_interaction(const TrtGeometry* geometry, int64_t n, const float* o, const float* d, const float* t,
                            const int64_t* prim, const float* bary, int with_uv, float* p, float* ng, float* ns,
                            int64_t* shape, float* uv, uint8_t* valid, int threads) {
  TRT_GUARD({
    const TrtGeometry& g = *geometry;
    trt::parallel_lanes(n, threads, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        const trt::scene::Interaction si = trt::scene::interaction(g, load3(o + 3 * i), load3(d + 3 * i), t[i], prim[i],
                                                                   bary[2 * i], bary[2 * i + 1], with_uv != 0);
        store3(p + 3 * i, si.p);
        store3(ng + 3 * i, si.n);
        store3(ns + 3 * i, si.ns);
        shape[i] = si.shape;
        uv[2 * i] = si.u, uv[2 * i + 1] = si.v;
        valid[i] = si.valid ? 1 : 0;
      }
    });
  })
}
