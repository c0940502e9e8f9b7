// The samplers of torchrt.sampling.samplers for one lane: pure functions of (pixel, sample index,
// dimension, seed), the same bits as the tensor code (integer arithmetic throughout; the float
// conversions are the tensor code's: 24 random bits times 2^-24, float64 sums for Halton).
//
// Every function here mirrors a function of torchrt/sampling/{hashing,lowdiscrepancy,samplers}.py
// and is held to it bit for bit by tests/sampling/test_native_samplers.py, on every sampler, for
// arbitrary pixels, indices, dimensions and seeds.
#pragma once

#include <cstdint>

extern "C" {
// torchrt/sampling/native.py packs a Sampler into this record.
struct TrtSampler {
  int32_t kind;     // 0 independent, 1 stratified, 2 halton, 3 sobol, 4 pmj02, 5 zsobol
  uint32_t seed;    // the render's seed stream, low 32 bits
  int64_t seed64;   // the full seed (zsobol's salt uses it through signed32, the rest through & MASK)
  int32_t spp;
  int32_t width, height;
  int32_t strat_nx, strat_ny;  // stratified: the grid (nx * ny = spp)
  int32_t zs_log2_spp, zs_digits;  // zsobol: the Morton digits
};
}

namespace trt {
namespace samplers {

enum Kind { kIndependent = 0, kStratified = 1, kHalton = 2, kSobol = 3, kPmj02 = 4, kZSobol = 5 };

// hashing.py pcg_hash (PCG-RXS-M-XS, Jarzynski and Olano 2020)
inline uint32_t pcg(uint32_t x) {
  const uint32_t state = x * 747796405u + 2891336453u;
  const uint32_t word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
  return (word >> 22u) ^ word;
}

// lowdiscrepancy.py to_unit_float: the top 24 bits as a float in [0, 1)
inline float unit_float(uint32_t x) { return static_cast<float>(x >> 8) * (1.0f / 16777216.0f); }

inline uint32_t reverse_bits(uint32_t x) {
  x = ((x >> 1) & 0x55555555u) | ((x & 0x55555555u) << 1);
  x = ((x >> 2) & 0x33333333u) | ((x & 0x33333333u) << 2);
  x = ((x >> 4) & 0x0F0F0F0Fu) | ((x & 0x0F0F0F0Fu) << 4);
  x = ((x >> 8) & 0x00FF00FFu) | ((x & 0x00FF00FFu) << 8);
  return (x >> 16) | (x << 16);
}

// lowdiscrepancy.py _laine_karras (Burley 2020)
inline uint32_t laine_karras(uint32_t x, uint32_t seed) {
  x += seed;
  x ^= x * 0x6C50B47Cu;
  x ^= x * 0xB82F1E52u;
  x ^= x * 0xC7AFE638u;
  x ^= x * 0x8D22F6E6u;
  return x;
}

inline uint32_t owen_scramble(uint32_t x, uint32_t seed) { return reverse_bits(laine_karras(reverse_bits(x), seed)); }

// The second Sobol dimension: the Pascal matrix mod 2 times the index (lowdiscrepancy.py _SOBOL_DIM1).
inline uint32_t sobol_dim1(uint32_t index) {
  uint32_t y = 0, v = 1u << 31;
#pragma GCC unroll 32
  for (int k = 0; k < 32; ++k) {
    y ^= (0u - ((index >> k) & 1u)) & v;
    v ^= v >> 1;
  }
  return y;
}

// hashing.py hash_uniform for one dimension
inline float hash_uniform(int64_t pixel, int64_t sample, int dim, uint32_t seed) {
  const uint32_t p = static_cast<uint32_t>(pixel) ^ static_cast<uint32_t>(static_cast<uint64_t>(pixel) >> 32);
  uint32_t h = pcg(pcg(seed * 0x9E3779B9u + static_cast<uint32_t>(dim)) ^ static_cast<uint32_t>(sample));
  h = pcg(h ^ p);
  return unit_float(h);
}

// samplers.py _pixel_hash and _seeds: the scrambling seed of dimension pair `dim` with `salt`
inline uint32_t pixel_hash(int64_t pixel) {
  return pcg(static_cast<uint32_t>(pixel)) ^ static_cast<uint32_t>(static_cast<uint64_t>(pixel) >> 32);
}
inline uint32_t pair_seed(uint32_t pixel_h, int dim, uint32_t seed, uint32_t salt) {
  return pcg(pixel_h ^ pcg(seed * 0x9E3779B9u + static_cast<uint32_t>(dim) * 0x85EBCA6Bu + salt));
}

// lowdiscrepancy.py permutation_element (Kensler 2013): element i of a random permutation of 0..n-1
inline uint32_t permutation_element(uint32_t i, uint32_t n, uint32_t p) {
  uint32_t w = n - 1;
  w |= w >> 1;
  w |= w >> 2;
  w |= w >> 4;
  w |= w >> 8;
  w |= w >> 16;
  uint32_t out = i;
  for (int round = 0; round < 64; ++round) {
    uint32_t v = out;
    v ^= p;
    v *= 0xE170893Du;
    v ^= p >> 16;
    v ^= (v & w) >> 4;
    v ^= p >> 8;
    v *= 0x0929EB3Fu;
    v ^= p >> 23;
    v ^= (v & w) >> 1;
    v *= 1u | (p >> 27);
    v *= 0x6935FA69u;
    v ^= (v & w) >> 11;
    v *= 0x74DCB303u;
    v ^= (v & w) >> 2;
    v *= 0x9E501CC3u;
    v ^= (v & w) >> 2;
    v *= 0xC860A3DFu;
    v &= w;
    v ^= v >> 5;
    out = v;
    if (out < n) break;
  }
  return static_cast<uint32_t>((static_cast<uint64_t>(out) + p) % n);
}

// lowdiscrepancy.py scrambled_radical_inverse for bases 2 and 3 (their digit permutations tabulated)
inline double scrambled_radical_inverse(int base, int64_t index, uint32_t seed) {
  static const uint8_t kPerm2[2][2] = {{0, 1}, {1, 0}};
  static const uint8_t kPerm3[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  double result = 0.0;
  const double inv = 1.0 / base;
  double scale = inv;
  int64_t rest = index;
  uint32_t prefix = 0;
  for (int k = 0; k < 64; ++k) {
    if (scale < 2.9802322387695312e-08) break;  // 2^-25
    const int64_t raw = rest % base;
    const uint32_t h = pcg(seed ^ pcg(prefix * 0x9E3779B9u + static_cast<uint32_t>(k)));
    const int digit = base == 2 ? kPerm2[h % 2][raw] : kPerm3[h % 6][raw];
    prefix = prefix * static_cast<uint32_t>(base) + static_cast<uint32_t>(raw);
    result = result + static_cast<double>(digit) * scale;
    rest = rest / base;
    scale *= inv;
  }
  const double top = 1.0 - 1.1102230246251565e-16;  // 1 - 2^-53
  return result > top ? top : result;
}

inline uint64_t spread16(uint64_t v) {
  v &= 0xFFFF;
  v = (v | (v << 8)) & 0x00FF00FFu;
  v = (v | (v << 4)) & 0x0F0F0F0Fu;
  v = (v | (v << 2)) & 0x33333333u;
  return (v | (v << 1)) & 0x55555555u;
}

inline int32_t signed32(int64_t x) { return static_cast<int32_t>(static_cast<uint32_t>(x)); }

// samplers.py Sampler._zsobol for the pair starting at `dim`
inline void zsobol_pair(const TrtSampler& s, int64_t pixel, int64_t index, int dim, float* out) {
  static const uint8_t kPerm4[24][4] = {
      {0, 1, 2, 3}, {0, 1, 3, 2}, {0, 2, 1, 3}, {0, 2, 3, 1}, {0, 3, 1, 2}, {0, 3, 2, 1}, {1, 0, 2, 3}, {1, 0, 3, 2},
      {1, 2, 0, 3}, {1, 2, 3, 0}, {1, 3, 0, 2}, {1, 3, 2, 0}, {2, 0, 1, 3}, {2, 0, 3, 1}, {2, 1, 0, 3}, {2, 1, 3, 0},
      {2, 3, 0, 1}, {2, 3, 1, 0}, {3, 0, 1, 2}, {3, 0, 2, 1}, {3, 1, 0, 2}, {3, 1, 2, 0}, {3, 2, 0, 1}, {3, 2, 1, 0}};
  const int64_t x = pixel % s.width, y = pixel / s.width;
  const int64_t morton = static_cast<int64_t>((spread16(x) | (spread16(y) << 1)) << s.zs_log2_spp) | index;
  const int odd = s.zs_log2_spp & 1;
  const uint32_t salt = static_cast<uint32_t>(signed32((int64_t(0x55555555) * (dim + 1)) ^ s.seed64));
  int64_t idx = 0;
  for (int i = s.zs_digits - 1; i >= odd; --i) {
    const int shift = 2 * i - odd;
    const int64_t digit = (morton >> shift) & 3;
    const uint32_t higher = static_cast<uint32_t>(morton >> (shift + 2));
    const uint32_t p = (pcg(higher ^ salt) >> 24) % 24;
    idx |= static_cast<int64_t>(kPerm4[p][digit]) << shift;
  }
  if (odd) {
    const uint32_t flip = pcg(static_cast<uint32_t>(morton >> 1) ^ salt) & 1u;
    idx |= (morton & 1) ^ flip;
  }
  const uint32_t i32 = static_cast<uint32_t>(idx);
  const uint32_t base = pcg(static_cast<uint32_t>(dim) * 0x9E3779B9u + s.seed);
  const uint32_t bx = base, by = pcg(base ^ 0x5BD1E995u);
  out[0] = unit_float(owen_scramble(reverse_bits(i32), bx));
  out[1] = unit_float(owen_scramble(sobol_dim1(i32), by));
}

// samplers.py Sampler._scrambled_sobol for the pair starting at `dim` (sobol shuffles the index, pmj02 does not)
inline void sobol_pair(const TrtSampler& s, uint32_t pixel_h, int64_t index, int dim, float* out) {
  uint32_t i32 = static_cast<uint32_t>(index);
  if (s.kind == kSobol) i32 = owen_scramble(i32, pair_seed(pixel_h, dim, s.seed, 3));
  out[0] = unit_float(owen_scramble(reverse_bits(i32), pair_seed(pixel_h, dim, s.seed, 4)));
  out[1] = unit_float(owen_scramble(sobol_dim1(i32), pair_seed(pixel_h, dim, s.seed, 5)));
}

inline float clamp_below_one(float x) { return x > 0.99999994f ? 0.99999994f : x; }  // clamp(max=1 - 2^-24)

// Sampler.get_2d: dimensions dim, dim + 1 of sample `index` of `pixel`
inline void pair(const TrtSampler& s, int64_t pixel, int64_t index, int dim, float* out) {
  switch (s.kind) {
    case kIndependent:
      out[0] = hash_uniform(pixel, index, dim, s.seed);
      out[1] = hash_uniform(pixel, index, dim + 1, s.seed);
      return;
    case kStratified: {
      const int64_t spp = s.spp;
      const int64_t rnd = index / spp, local = index % spp;
      const uint32_t seed = pair_seed(pixel_hash(pixel), dim, s.seed, 6) ^ static_cast<uint32_t>(rnd);
      const uint32_t stratum = permutation_element(static_cast<uint32_t>(local), static_cast<uint32_t>(spp), seed);
      const float jx = hash_uniform(pixel, index, dim, s.seed), jy = hash_uniform(pixel, index, dim + 1, s.seed);
      out[0] = clamp_below_one((static_cast<float>(stratum % s.strat_nx) + jx) / static_cast<float>(s.strat_nx));
      out[1] = clamp_below_one((static_cast<float>(stratum / s.strat_nx) + jy) / static_cast<float>(s.strat_ny));
      return;
    }
    case kHalton: {
      const uint32_t ph = pixel_hash(pixel);
      out[0] = clamp_below_one(static_cast<float>(scrambled_radical_inverse(2, index, pair_seed(ph, dim, s.seed, 1))));
      out[1] = clamp_below_one(static_cast<float>(scrambled_radical_inverse(3, index, pair_seed(ph, dim, s.seed, 2))));
      return;
    }
    case kZSobol:
      zsobol_pair(s, pixel, index, dim, out);
      return;
    default:
      sobol_pair(s, pixel_hash(pixel), index, dim, out);
  }
}

// Sampler.get_pairs: `count` pairs from `dim` (2 count values)
inline void pairs(const TrtSampler& s, int64_t pixel, int64_t index, int dim, int count, float* out) {
  for (int k = 0; k < count; ++k) pair(s, pixel, index, dim + 2 * k, out + 2 * k);
}

// Sampler.get_pairs for lanes [0, n), structure of arrays: dimension dim + k of lane i at
// out[k * stride + i] (k < 2 count). The same bits as pairs(); the independent, Sobol and pmj02
// samplers run as loops over the lanes that the compiler vectorizes (the per-dimension hashes are
// computed once per call), the others lane by lane.
inline void pairs_soa(const TrtSampler& s, const int64_t* pixel, const int64_t* index, int64_t n, int dim, int count,
                      float* out, int64_t stride) {
  if (s.kind == kIndependent) {
    for (int k = 0; k < 2 * count; ++k) {
      const uint32_t first = pcg(s.seed * 0x9E3779B9u + static_cast<uint32_t>(dim + k));
      float* o = out + k * stride;
#pragma omp simd
      for (int64_t i = 0; i < n; ++i) {
        const uint64_t px = static_cast<uint64_t>(pixel[i]);
        const uint32_t p = static_cast<uint32_t>(px) ^ static_cast<uint32_t>(px >> 32);
        const uint32_t h = pcg(pcg(first ^ static_cast<uint32_t>(index[i])) ^ p);
        o[i] = unit_float(h);
      }
    }
    return;
  }
  if (s.kind == kSobol || s.kind == kPmj02) {
    const bool shuffle = s.kind == kSobol;
    for (int k = 0; k < count; ++k) {
      const uint32_t d = static_cast<uint32_t>(dim + 2 * k);
      const uint32_t base = s.seed * 0x9E3779B9u + d * 0x85EBCA6Bu;
      const uint32_t c3 = pcg(base + 3u), c4 = pcg(base + 4u), c5 = pcg(base + 5u);
      float* ox = out + (2 * k) * stride;
      float* oy = out + (2 * k + 1) * stride;
#pragma omp simd
      for (int64_t i = 0; i < n; ++i) {
        const uint64_t px = static_cast<uint64_t>(pixel[i]);
        const uint32_t ph = pcg(static_cast<uint32_t>(px)) ^ static_cast<uint32_t>(px >> 32);
        uint32_t i32 = static_cast<uint32_t>(index[i]);
        const uint32_t shuffled = owen_scramble(i32, pcg(ph ^ c3));
        i32 = shuffle ? shuffled : i32;
        ox[i] = unit_float(owen_scramble(reverse_bits(i32), pcg(ph ^ c4)));
        oy[i] = unit_float(owen_scramble(sobol_dim1(i32), pcg(ph ^ c5)));
      }
    }
    return;
  }
  float v[128];
  for (int64_t i = 0; i < n; ++i) {
    pairs(s, pixel[i], index[i], dim, count, v);
    for (int k = 0; k < 2 * count; ++k) out[k * stride + i] = v[k];
  }
}

}  // namespace samplers
}  // namespace trt
