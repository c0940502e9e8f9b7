// Fused edge-aware filter taps and history reprojection for the denoisers (denoise/native.py).
//
// Plain C++17 with a C ABI (loaded through ctypes), no Python or torch headers. Every buffer is
// float32, contiguous, planar (B, C, H, W). The functions compute what the tensor code of
// denoise/guides.py (edge_aware_average) and denoise/reprojection.py (reproject) computes, in one
// pass over the image instead of one tensor operation per tap: each output row is accumulated tap
// by tap in row buffers that stay in the L1 cache, with loops over the row the compiler vectorizes.
// exp and log are evaluated by the branch-free polynomials below (relative error about 2e-7), which
// vectorize where the C library's do not.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <exception>
#include <functional>
#include <limits>
#include <stdexcept>
#include <string>
#include <system_error>
#include <thread>
#include <vector>
#if defined(__SSE__)
#include <xmmintrin.h>
#endif

#define DN_API extern "C" __attribute__((visibility("default")))

// Every exported function returns 0, or -1 with its message kept per thread (dn_last_error): no C++
// exception crosses the C ABI, where it would end the Python process.
#define DN_GUARD(...)                            \
  try {                                           \
    __VA_ARGS__;                                  \
    return 0;                                     \
  } catch (const std::exception& dn_exc__) {      \
    t_error = dn_exc__.what();                    \
    return -1;                                    \
  } catch (...) {                                 \
    t_error = "unknown C++ exception";            \
    return -1;                                    \
  }

namespace {

thread_local std::string t_error;

// Throws std::invalid_argument naming `what` unless `ok` (the last line behind the Python checks).
inline void require(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(what);
}

// Image sizes whose pixel indices fit the int32 arithmetic of the gathers: B, H, W >= 0 and H * W < 2^31.
inline void require_image(int B, int H, int W, const char* what) {
  require(B >= 0 && H >= 0 && W >= 0 && static_cast<int64_t>(H) * W < (int64_t(1) << 31), what);
}

constexpr float kExpMin = -80.0f;  // denoise.guides.EXP_MIN
constexpr int64_t kTile = 256;     // pixels per column tile
const float kWeightMin = std::exp(kExpMin);

inline float bits_to_float(int32_t i) {
  float f;
  std::memcpy(&f, &i, sizeof f);
  return f;
}

inline int32_t float_to_bits(float f) {
  int32_t i;
  std::memcpy(&i, &f, sizeof i);
  return i;
}

// exp(x) for x in [kExpMin, 0.5]: 2^n e^r with |r| <= ln2 / 2, a degree-6 polynomial for e^r. NaN
// gives NaN, as torch's exp does, without reaching the int cast (undefined for NaN): std::min and
// std::max pass a NaN first argument through.
inline float fast_exp(float x) {
  const bool nan = !(x == x);
  x = nan ? 0.0f : std::min(std::max(x, kExpMin), 0.5f);
  // round to nearest by the 1.5 * 2^23 trick (vectorizes where nearbyint does not)
  const float n = (x * 1.44269504088896341f + 12582912.0f) - 12582912.0f;
  const float r = (x - n * 0.693145751953125f) - n * 1.42860682030941723212e-6f;
  float p = 1.0f / 720.0f;
  p = p * r + 1.0f / 120.0f;
  p = p * r + 1.0f / 24.0f;
  p = p * r + 1.0f / 6.0f;
  p = p * r + 0.5f;
  p = p * r + 1.0f;
  p = p * r + 1.0f;
  const float e = p * bits_to_float((static_cast<int32_t>(n) + 127) << 23);
  return nan ? std::numeric_limits<float>::quiet_NaN() : e;
}

// log(x) for normal positive x: x = m 2^e with m in [sqrt(1/2), sqrt(2)), log m = 2 atanh(s).
inline float fast_log(float x) {
  const int32_t i = float_to_bits(x);
  int32_t e = ((i >> 23) & 0xff) - 127;
  float m = bits_to_float((i & 0x007fffff) | 0x3f800000);  // [1, 2)
  const bool big = m > 1.41421356f;
  m = big ? m * 0.5f : m;
  e = big ? e + 1 : e;
  const float s = (m - 1.0f) / (m + 1.0f);
  const float s2 = s * s;
  float p = 1.0f / 9.0f;
  p = p * s2 + 1.0f / 7.0f;
  p = p * s2 + 1.0f / 5.0f;
  p = p * s2 + 1.0f / 3.0f;
  p = p * s2 + 1.0f;
  return 2.0f * s * p + static_cast<float>(e) * 0.69314718055994531f;
}

// Runs fn(row) for rows [0, rows) on up to `threads` threads (the calling one included). A thread
// that cannot be started leaves its rows to the caller; an exception on any thread is rethrown here.
void parallel_rows(int64_t rows, int threads, const std::function<void(int64_t, int64_t)>& fn) {
  threads = static_cast<int>(std::max<int64_t>(1, std::min<int64_t>(threads, rows)));
  if (threads == 1) {
    fn(0, rows);
    return;
  }
  const int64_t chunk = (rows + threads - 1) / threads;
  std::vector<std::exception_ptr> errors(static_cast<size_t>(threads));
  std::vector<std::thread> pool;
  std::vector<std::pair<int64_t, int64_t>> inline_rows{{0, std::min(rows, chunk)}};
  for (int t = 1; t < threads; ++t) {
    const int64_t r0 = t * chunk, r1 = std::min(rows, r0 + chunk);
    if (r0 >= r1) continue;
    try {
      pool.emplace_back([&fn, &errors, t, r0, r1] {
        try {
          fn(r0, r1);
        } catch (...) {
          errors[static_cast<size_t>(t)] = std::current_exception();
        }
      });
    } catch (const std::system_error&) {
      inline_rows.emplace_back(r0, r1);
    }
  }
  try {
    for (const auto& [r0, r1] : inline_rows) fn(r0, r1);
  } catch (...) {
    errors[0] = std::current_exception();
  }
  for (auto& th : pool) th.join();
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
}

struct EdgeArgs {
  const float* values;  // (B, C, H, W)
  int channels;
  const float* variance;  // (B, 1, H, W) or null
  const float* lum;       // (B, 1, H, W) or null
  const float* neg_inv_l; // (B, 1, H, W), with lum
  const float* depth;     // (B, 1, H, W)
  const float* gradient;  // (B, 2, H, W)
  const float* normal;    // (B, 3, H, W)
  const float* label;     // (B, 1, H, W)
  const float* depth_eps; // (B, 1, H, W)
  const uint8_t* active;  // (B, H, W) or null: pixels to compute (others copy their input)
  const int32_t* tap_y;
  const int32_t* tap_x;
  const float* tap_w;
  int taps;
  float center;
  int stride;
  float depth_scale;
  float sigma_n;
  int B, H, W;
  float* out;      // (B, C, H, W)
  float* out_var;  // (B, 1, H, W) or null
};

// The edge-stopping weight of one tap for pixels [x0, x1) of a row: w[x] = exp(log w_z + log w_n + log w_l),
// -80 where the labels differ (denoise.guides.edge_aware_average). Branch-free, so it vectorizes.
// Squarings >= 0: sigma_n = 2^Squarings, and w_n = dot^sigma_n by repeated squaring (no log; tiny powers
// flush to zero, see FlushDenormals) times exp of the other terms; -1: the general exp(sigma_n log dot).
template <bool HasLum, int Squarings>
void tap_weights(const float* __restrict z, const float* __restrict zq, const float* __restrict eps,
                 const float* __restrict gx, const float* __restrict gy, float kx, float ky, float depth_scale,
                 const float* __restrict n0, const float* __restrict n1, const float* __restrict n2,
                 const float* __restrict m0, const float* __restrict m1, const float* __restrict m2,
                 const float* __restrict lab, const float* __restrict labq, const float* __restrict lp,
                 const float* __restrict lq, const float* __restrict nil, float sigma_n, int64_t x0, int64_t x1,
                 float* __restrict w) {
  for (int64_t x = x0; x < x1; ++x) {
    const float slope = std::fabs(gx[x] * kx + gy[x] * ky);
    // e: minus the log of the depth and luminance weights
    float e = std::fabs(zq[x] - z[x]) / (eps[x] + slope * depth_scale);
    const float dot = std::max(m0[x] * n0[x] + m1[x] * n1[x] + m2[x] * n2[x], 1e-30f);
    if (HasLum) e -= std::fabs(lq[x] - lp[x]) * nil[x];
    const bool same = labq[x] == lab[x];
    if (Squarings >= 0) {
      float p = std::min(dot, 1.0f);
      for (int i = 0; i < Squarings; ++i) p *= p;
      const float v = fast_exp(-e) * p;
      w[x] = same ? std::max(v, kWeightMin) : kWeightMin;
    } else {
      const float v = sigma_n * fast_log(dot) - e;
      w[x] = fast_exp(same ? v : kExpMin);
    }
  }
}

// Flush-to-zero for the calling thread while it lives (x86): the products of repeated squaring fall
// far below FLT_MIN, where denormal arithmetic is slow. Not denormals-are-zero: a denormal input is
// rare (no penalty otherwise) and counts as itself, as in torch, so inf times it stays inf.
struct FlushDenormals {
#if defined(__SSE__)
  unsigned saved = _mm_getcsr();
  FlushDenormals() { _mm_setcsr(saved | 0x8000); }
  ~FlushDenormals() { _mm_setcsr(saved); }
#endif
};

inline void add_weighted(float* __restrict acc, const float* __restrict v, const float* __restrict w, float h,
                         int64_t x0, int64_t x1) {
  for (int64_t x = x0; x < x1; ++x) acc[x] += v[x] * w[x] * h;
}

inline void add_weight(float* __restrict acc, const float* __restrict w, float h, int64_t x0, int64_t x1) {
  for (int64_t x = x0; x < x1; ++x) acc[x] += w[x] * h;
}

// (v w) w h2, as the tensor code: w >= exp(-80) is normal, so an infinite v stays infinite (w * w first
// underflows to 0 for w < 1e-19 and makes inf * 0 = NaN).
inline void add_weighted_sq(float* __restrict acc, const float* __restrict v, const float* __restrict w, float h2,
                            int64_t x0, int64_t x1) {
  for (int64_t x = x0; x < x1; ++x) acc[x] += v[x] * w[x] * w[x] * h2;
}

void edge_aware_rows(const EdgeArgs& a, int64_t row0, int64_t row1) {
  const FlushDenormals ftz;
  const int64_t H = a.H, W = a.W, HW = H * W;
  const int C = a.channels;
  const int squarings = a.sigma_n == 128.0f ? 7 : -1;  // the paper's sigma_n has the fast path
  std::vector<float> acc(static_cast<size_t>(C) * W), vacc(W), wsum(W), wbuf(W);
  for (int64_t br = row0; br < row1; ++br) {
    const int64_t b = br / H, y = br % H;
    const int64_t row = b * HW + y * W;  // offset of (b, y, 0) in a one-channel plane
    const float* vals = a.values + static_cast<int64_t>(C) * b * HW + y * W;
    bool any = true;
    if (a.active) {
      any = false;
      for (int64_t x = 0; x < W; ++x) any |= a.active[row + x] != 0;
    }
    if (any) {
      const float* n0 = a.normal + 3 * b * HW + y * W;
      const float* gx = a.gradient + 2 * b * HW + y * W;
      for (int c = 0; c < C; ++c)
        for (int64_t x = 0; x < W; ++x) acc[c * W + x] = vals[c * HW + x] * a.center;
      for (int64_t x = 0; x < W; ++x) wsum[x] = a.center;
      if (a.variance)
        for (int64_t x = 0; x < W; ++x) vacc[x] = a.variance[row + x] * (a.center * a.center);
      // column tiles keep a tap's inputs and the row's accumulators in the L1 cache; with an active
      // mask only the runs of active pixels are computed
      for (int64_t t0 = 0; t0 < W;) {
        if (a.active) {
          while (t0 < W && !a.active[row + t0]) ++t0;
          if (t0 >= W) break;
        }
        int64_t t1 = std::min<int64_t>(W, t0 + kTile);
        if (a.active) {
          int64_t e = t0;
          while (e < t1 && a.active[row + e]) ++e;
          t1 = e;
        }
        const int64_t tile_end = t1;
        for (int k = 0; k < a.taps; ++k) {
          const int64_t dy = static_cast<int64_t>(a.tap_y[k]) * a.stride;
          const int64_t dx = static_cast<int64_t>(a.tap_x[k]) * a.stride;
          const int64_t qy = y + dy;
          if (qy < 0 || qy >= H) continue;  // outside the image: weight exp(-80), nothing for these sums
          const int64_t x0 = std::max<int64_t>(t0, -dx), x1 = std::min<int64_t>(t1, W - dx);
          if (x0 >= x1) continue;
          const int64_t qrow = b * HW + qy * W + dx;  // q = (b, qy, x + dx)
          const float* m0 = a.normal + 3 * b * HW + qy * W + dx;
          const float kx = static_cast<float>(a.tap_x[k]), ky = static_cast<float>(a.tap_y[k]);
          float* w = wbuf.data();
          if (a.lum && squarings == 7) {
            tap_weights<true, 7>(a.depth + row, a.depth + qrow, a.depth_eps + row, gx, gx + HW, kx, ky,
                                 a.depth_scale, n0, n0 + HW, n0 + 2 * HW, m0, m0 + HW, m0 + 2 * HW, a.label + row,
                                 a.label + qrow, a.lum + row, a.lum + qrow, a.neg_inv_l + row, a.sigma_n, x0, x1,
                                 w);
          } else if (squarings == 7) {
            tap_weights<false, 7>(a.depth + row, a.depth + qrow, a.depth_eps + row, gx, gx + HW, kx, ky,
                                  a.depth_scale, n0, n0 + HW, n0 + 2 * HW, m0, m0 + HW, m0 + 2 * HW, a.label + row,
                                  a.label + qrow, nullptr, nullptr, nullptr, a.sigma_n, x0, x1, w);
          } else if (a.lum) {
            tap_weights<true, -1>(a.depth + row, a.depth + qrow, a.depth_eps + row, gx, gx + HW, kx, ky,
                              a.depth_scale, n0, n0 + HW, n0 + 2 * HW, m0, m0 + HW, m0 + 2 * HW, a.label + row,
                              a.label + qrow, a.lum + row, a.lum + qrow, a.neg_inv_l + row, a.sigma_n, x0, x1, w);
          } else {
            tap_weights<false, -1>(a.depth + row, a.depth + qrow, a.depth_eps + row, gx, gx + HW, kx, ky,
                               a.depth_scale, n0, n0 + HW, n0 + 2 * HW, m0, m0 + HW, m0 + 2 * HW, a.label + row,
                               a.label + qrow, nullptr, nullptr, nullptr, a.sigma_n, x0, x1, w);
          }
          const float hk = a.tap_w[k];
          add_weight(wsum.data(), w, hk, x0, x1);
          const float* valq = a.values + static_cast<int64_t>(C) * b * HW + qy * W + dx;
          for (int c = 0; c < C; ++c) add_weighted(acc.data() + c * W, valq + c * HW, w, hk, x0, x1);
          if (a.variance) add_weighted_sq(vacc.data(), a.variance + qrow, w, hk * hk, x0, x1);
        }
        t0 = tile_end;
      }
    }
    for (int c = 0; c < C; ++c) {
      float* o = a.out + static_cast<int64_t>(C) * b * HW + c * HW + y * W;
      for (int64_t x = 0; x < W; ++x) {
        const bool on = any && (!a.active || a.active[row + x]);
        o[x] = on ? acc[c * W + x] / wsum[x] : vals[c * HW + x];
      }
    }
    if (a.out_var && a.variance) {
      for (int64_t x = 0; x < W; ++x) {
        const bool on = any && (!a.active || a.active[row + x]);
        a.out_var[row + x] = on ? vacc[x] / (wsum[x] * wsum[x]) : a.variance[row + x];
      }
    }
  }
}

}  // namespace

DN_API int dn_version() { return 2; }

// The message of the calling thread's last failed call ("" when none failed).
DN_API const char* dn_last_error() { return t_error.c_str(); }

DN_API const char* dn_source_hash() {
#ifdef DN_SOURCE_HASH
  return DN_SOURCE_HASH;
#else
  return "";
#endif
}

// The weighted average of denoise.guides.edge_aware_average over all B * H rows.
DN_API int dn_edge_aware(const float* values, int channels, const float* variance, const float* lum,
                   const float* neg_inv_l, const float* depth, const float* gradient, const float* normal,
                   const float* label, const float* depth_eps, const uint8_t* active, const int32_t* tap_y,
                   const int32_t* tap_x, const float* tap_w, int taps, float center, int stride,
                   float depth_scale, float sigma_n, int B, int H, int W, float* out, float* out_var,
                   int threads) {
  DN_GUARD({
    require_image(B, H, W, "dn_edge_aware: image too large");
    require(channels >= 1 && taps >= 0 && stride >= 1, "dn_edge_aware: bad channels, taps or stride");
    const EdgeArgs a{values, channels, variance, lum,    neg_inv_l, depth,   gradient,    normal,
                     label,  depth_eps, active,  tap_y,  tap_x,     tap_w,   taps,        center,
                     stride, depth_scale, sigma_n, B,    H,         W,       out,         out_var};
    parallel_rows(static_cast<int64_t>(B) * H, threads,
                  [&a](int64_t r0, int64_t r1) { edge_aware_rows(a, r0, r1); });
  })
}

// denoise.filters._luminance_terms for 3-channel images: the luminance and
// -1 / (sigma_l sqrt(g3x3(Var)) + eps_l), g3x3 the binomial 1-2-1 blur with clamped borders.
DN_API int dn_luminance_terms(const float* illum, const float* variance, int B, int H, int W, float sigma_l,
                               float lum_eps, float* lum, float* neg_inv_l, int threads) {
  DN_GUARD({
    require_image(B, H, W, "dn_luminance_terms: image too large");
    const int64_t HW = static_cast<int64_t>(H) * W;
    parallel_rows(static_cast<int64_t>(B) * H, threads, [&](int64_t r0, int64_t r1) {
      for (int64_t br = r0; br < r1; ++br) {
        const int64_t b = br / H, y = br % H;
        const float* v = variance + b * HW;
        const int64_t ys[3] = {std::max<int64_t>(y - 1, 0), y, std::min<int64_t>(y + 1, H - 1)};
        const float wy[3] = {0.25f, 0.5f, 0.25f};
        const float* c = illum + 3 * b * HW + y * W;
        for (int64_t x = 0; x < W; ++x) {
          lum[b * HW + y * W + x] = 0.2126f * c[x] + 0.7152f * c[x + HW] + 0.0722f * c[x + 2 * HW];
          const int64_t xs[3] = {std::max<int64_t>(x - 1, 0), x, std::min<int64_t>(x + 1, W - 1)};
          float g = 0.0f;
          for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) g += wy[i] * wy[j] * v[ys[i] * W + xs[j]];
          neg_inv_l[b * HW + y * W + x] = -1.0f / (sigma_l * std::sqrt(g) + lum_eps);
        }
      }
    });
  })
}

// denoise.guides.make_guides without the slope table: depth (0 on background), the one-sided depth
// gradient of smaller magnitude per axis, unit normals ((0, 0, 1) on background and zero normals),
// the surface/background label and eps_z = max(depth_eps |z|, FLT_MIN).
DN_API int dn_guides(const float* depth_in, const float* normal_in, int B, int H, int W, float depth_eps,
                      float* depth, float* gradient, float* normal, float* label, float* eps, int threads) {
  DN_GUARD({
    require_image(B, H, W, "dn_guides: image too large");
    const int64_t HW = static_cast<int64_t>(H) * W;
    auto bg_at = [&](int64_t i) { return !std::isfinite(depth_in[i]); };
    parallel_rows(static_cast<int64_t>(B) * H, threads, [&](int64_t r0, int64_t r1) {
      for (int64_t br = r0; br < r1; ++br) {
        const int64_t b = br / H, y = br % H;
        for (int64_t x = 0; x < W; ++x) {
          const int64_t p = b * HW + y * W + x;
          const bool bg = bg_at(p);
          const float z = bg ? 0.0f : depth_in[p];
          depth[p] = z;
          label[p] = bg ? 2.0f : 1.0f;
          eps[p] = std::max(depth_eps * std::fabs(z), 1.17549435e-38f);
          const float* n = normal_in + 3 * b * HW + y * W + x;
          const float len = std::sqrt(n[0] * n[0] + n[HW] * n[HW] + n[2 * HW] * n[2 * HW]);
          float* o = normal + 3 * b * HW + y * W + x;
          const bool up = bg || len < 1e-12f;
          const float inv = 1.0f / std::max(len, 1e-12f);
          o[0] = up ? 0.0f : n[0] * inv;
          o[HW] = up ? 0.0f : n[HW] * inv;
          o[2 * HW] = up ? 1.0f : n[2 * HW] * inv;
          for (int axis = 0; axis < 2; ++axis) {
            const int64_t step = axis == 0 ? 1 : W;
            const bool has_f = axis == 0 ? x + 1 < W : y + 1 < H;
            const bool has_b = axis == 0 ? x > 0 : y > 0;
            const bool ok_f = !bg && has_f && !bg_at(p + step);
            const bool ok_b = !bg && has_b && !bg_at(p - step);
            const float d_f = ok_f ? depth_in[p + step] - z : 0.0f;
            const float d_b = ok_b ? z - depth_in[p - step] : 0.0f;
            float g = 0.0f;
            if (ok_f && ok_b) g = std::fabs(d_f) <= std::fabs(d_b) ? d_f : d_b;
            else if (ok_f) g = d_f;
            else if (ok_b) g = d_b;
            gradient[2 * b * HW + axis * HW + y * W + x] = g;
          }
        }
      }
    });
  })
}

// denoise.reprojection.reproject: the four bilinear taps of every pixel read back along the motion
// vectors, each tested for depth, normal, background and mesh-id consistency; the C history
// channels and the history length averaged over the consistent taps. Row by row, tap by tap, in
// loops over the row that vectorize (with gathers for the previous frame's values).
DN_API int dn_reproject(const float* history, int channels, const float* history_len, const float* motion,
                         const float* depth, const float* normal, const float* prev_depth, const float* prev_normal,
                         const float* mesh_id, const float* prev_mesh_id, int B, int H, int W,
                         float depth_threshold, float normal_threshold, float min_weight, float* out,
                         float* out_len, uint8_t* valid, int threads) {
  DN_GUARD({
    require_image(B, H, W, "dn_reproject: image too large");
    require(channels >= 1, "dn_reproject: channels must be >= 1");
    const int64_t HW = static_cast<int64_t>(H) * W;
    const int C = channels;
    const bool use_ids = mesh_id != nullptr && prev_mesh_id != nullptr;
    parallel_rows(static_cast<int64_t>(B) * H, threads, [&](int64_t r0, int64_t r1) {
      std::vector<float> z(W), n0(W), n1(W), n2(W), ax(W), ay(W), wsum(W), acc(static_cast<size_t>(C + 1) * W);
      std::vector<float> wk(4 * static_cast<size_t>(W));
      std::vector<int32_t> x0(W), y0(W), qi(4 * static_cast<size_t>(W));
      std::vector<uint8_t> bg(W);
      for (int64_t br = r0; br < r1; ++br) {
        const int64_t b = br / H, y = br % H;
        const int64_t row = b * HW + y * W;
        const float* mx = motion + 2 * b * HW + y * W;
        const float* my = mx + HW;
        const float* nr = normal + 3 * b * HW + y * W;
        const float* pz = prev_depth + b * HW;
        const float* pn = prev_normal + 3 * b * HW;
        const float* pid = use_ids ? prev_mesh_id + b * HW : nullptr;
        for (int64_t x = 0; x < W; ++x) {
          const float zc = depth[row + x];
          const bool is_bg = std::isinf(zc) && zc > 0;
          bg[x] = is_bg;
          z[x] = is_bg ? 0.0f : zc;
          const float a0 = nr[x], a1 = nr[x + HW], a2 = nr[x + 2 * HW];
          const float inv = 1.0f / std::max(std::sqrt(a0 * a0 + a1 * a1 + a2 * a2), 1e-12f);
          n0[x] = a0 * inv, n1[x] = a1 * inv, n2[x] = a2 * inv;
          // the continuous previous position in units where pixel centres are integers
          const float px = static_cast<float>(x) + 0.5f + mx[x] - 0.5f;
          const float py = static_cast<float>(y) + 0.5f + my[x] - 0.5f;
          const float fx = std::floor(px), fy = std::floor(py);
          ax[x] = px - fx, ay[x] = py - fy;
          // a NaN or infinite motion vector lands outside the image (the cast of NaN is undefined)
          x0[x] = static_cast<int32_t>(fx == fx ? std::max(std::min(fx, 1e9f), -1e9f) : -1e9f);
          y0[x] = static_cast<int32_t>(fy == fy ? std::max(std::min(fy, 1e9f), -1e9f) : -1e9f);
          wsum[x] = 0.0f;
        }
        for (int k = 0; k < 4; ++k) {
          const int32_t ox = k & 1, oy = k >> 1;
          float* w = wk.data() + k * W;
          int32_t* q = qi.data() + k * W;
          for (int64_t x = 0; x < W; ++x) {
            const int32_t qx = x0[x] + ox, qy = y0[x] + oy;
            const bool inside = qx >= 0 && qx < W && qy >= 0 && qy < H;
            // an outside tap reads the nearest border pixel with weight 0, as the tensor code's clamped
            // index does (so a NaN or inf there reaches both results alike: 0 * inf is NaN)
            const int32_t i = std::min(std::max(qy, 0), H - 1) * W + std::min(std::max(qx, 0), W - 1);
            q[x] = i;
            const float zq = pz[i];
            const bool bgq = std::isinf(zq) && zq > 0;
            const float m0 = pn[i], m1 = pn[i + HW], m2 = pn[i + 2 * HW];
            const float inv = 1.0f / std::max(std::sqrt(m0 * m0 + m1 * m1 + m2 * m2), 1e-12f);
            const float dot = (n0[x] * m0 + n1[x] * m1 + n2[x] * m2) * inv;
            const float rel = std::fabs(z[x] - (bgq ? 0.0f : zq)) / std::max(std::fabs(z[x]), 1.17549435e-38f);
            const bool surface_ok = rel < depth_threshold && dot > normal_threshold;
            bool ok = inside && ((bg[x] || bgq) ? (bg[x] && bgq) : surface_ok);
            if (use_ids) ok = ok && mesh_id[row + x] == pid[i];
            const float wt = (ox ? ax[x] : 1.0f - ax[x]) * (oy ? ay[x] : 1.0f - ay[x]);
            w[x] = ok ? wt : 0.0f;
            wsum[x] += w[x];
          }
        }
        for (int c = 0; c <= C; ++c) {
          const float* src = c < C ? history + (static_cast<int64_t>(C) * b + c) * HW : history_len + b * HW;
          float* dst = acc.data() + c * W;
          for (int64_t x = 0; x < W; ++x) dst[x] = 0.0f;
          for (int k = 0; k < 4; ++k) {
            const float* w = wk.data() + k * W;
            const int32_t* q = qi.data() + k * W;
            for (int64_t x = 0; x < W; ++x) dst[x] += src[q[x]] * w[x];
          }
        }
        for (int64_t x = 0; x < W; ++x) valid[row + x] = wsum[x] > min_weight ? 1 : 0;
        for (int c = 0; c <= C; ++c) {
          float* dst = c < C ? out + (static_cast<int64_t>(C) * b + c) * HW + y * W : out_len + row;
          const float* src = acc.data() + c * W;
          for (int64_t x = 0; x < W; ++x) {
            const bool v = wsum[x] > min_weight;
            dst[x] = v ? src[x] / std::max(wsum[x], min_weight) : 0.0f;
          }
        }
      }
    });
  })
}
