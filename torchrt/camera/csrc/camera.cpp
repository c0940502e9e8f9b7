// The cameras' C ABI: camera rays for (pixel, sample index) lanes (torchrt/camera/native.py).
#include "camera.h"

#include "shared.h"

// Rays of lanes (pixel[i], index[i]): origin and direction (n, 3) float32, the sampler's dimensions 0-3 as
// the film jitter and the lens sample.
TRT_API int trt_camera_rays(const TrtCamera* camera, const TrtSampler* sampler, int64_t n, const int64_t* pixel,
                            const int64_t* index, float* origin, float* direction, int threads) {
  TRT_GUARD({
    trt::require(camera->kind == 0 || camera->kind == 1, "trt_camera_rays: unknown camera kind");
    trt::require(camera->width >= 1, "trt_camera_rays: the image width must be positive");
    trt::require(sampler->kind >= 0 && sampler->kind <= 5, "trt_camera_rays: unknown sampler kind");
    const TrtCamera& c = *camera;
    const TrtSampler& s = *sampler;
    trt::parallel_lanes(n, threads, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) trt::camera::ray(c, s, pixel[i], index[i], origin + 3 * i, direction + 3 * i);
    });
  })
}
