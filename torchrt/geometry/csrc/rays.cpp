// Native ray queries for torchrt: the binned-SAH build, the collapse into wide nodes, and
// closest-hit / any-hit traversal. Plain C ABI (loaded through ctypes), no Python or torch headers,
// so it compiles in about a second.
//
// Exactness contract (tested in tests/geometry/test_native.py): every floating-point operation
// that decides a result is the same operation, in the same order and precision, as the tensor
// code in torchrt/geometry/{bvh,bounds,triangles,spheres,traversal}.py. The file must be built with
// -ffp-contract=off (no fused multiply-add) and without -ffast-math; see setup.py.
//
//  * build_bvh replicates torchrt.geometry.bvh.build_bvh(axes="longest") node for node.
//  * The traversal keys each candidate hit by max(t, entry distance of its leaf box) and breaks
//    exact ties by the lower primitive id (torchrt.geometry.traversal documents why): the result
//    is then the same for any visiting order and any node width, so wide nodes visited near-first
//    give the bits the binary tensor traversal gives.
//
// References: Wald 2007 (binned SAH); Woop, Benthin, Wald 2013 (watertight triangles);
// Williams et al. 2005 and pbrt-v4 Bounds3::IntersectP (robust slabs); Haines et al. 2019 (spheres);
// Wald et al. 2008 and Embree's BVH8 (wide nodes from a binary tree).

#include <algorithm>
#include <cfloat>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <vector>

#include "rays.h"
#include "shared.h"

#if defined(__SSE__)
#include <immintrin.h>  // SSE always on x86-64; AVX where the build enables it
#endif

namespace {

constexpr double kEps32 = 1.0 / 16777216.0;  // 2^-24

constexpr double gamma_d(int n) { return n * kEps32 / (1.0 - n * kEps32); }
// torch multiplies a float32 tensor by a Python float in float32: the constant is rounded first.
const float kG2 = static_cast<float>(gamma_d(2));
const float kG3 = static_cast<float>(gamma_d(3));
const float kG5 = static_cast<float>(gamma_d(5));
const float kFarScale = static_cast<float>(1.0 + 2.0 * gamma_d(3));

using trt::sum3;  // shared.h: torch's order of a sum over 3 terms

using trt::parallel_for;  // shared.h: the library's thread pool (pool.cpp)

// ------------------------------------------------------------------------------------------------
// Build: torchrt.geometry.bvh.build_bvh with axes="longest", operation for operation.

inline float box_area(const float lo[3], const float hi[3]) {
  float d[3];
  for (int a = 0; a < 3; ++a) {
    float e = hi[a] - lo[a];
    d[a] = e < 0.0f ? 0.0f : e;  // clamp(min=0); -inf (empty) becomes 0
  }
  float s = d[0] * d[1];
  s = s + d[1] * d[2];
  s = s + d[2] * d[0];
  return 2.0f * s;
}

struct PrimRec {
  float lo[3], hi[3], c[3];
  int64_t id;
};

struct OpenNode {
  int64_t start, count, id;
};

struct BuildOut {
  float* bounds;  // (2P-1 + 1) x 6
  int64_t* first;
  int64_t* count;
};

// The per-node work of one level, in phases that also run split over threads for the few large
// nodes near the root. Every merge is a min, a max or an integer sum, so the result does not
// depend on how a node's primitives are split into blocks.
struct NodeBounds {
  float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  float clo[3] = {INFINITY, INFINITY, INFINITY}, chi[3] = {-INFINITY, -INFINITY, -INFINITY};
  void add(const PrimRec* p, int64_t n) {
    for (int64_t i = 0; i < n; ++i) {
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], p[i].lo[a]);
        hi[a] = std::max(hi[a], p[i].hi[a]);
        clo[a] = std::min(clo[a], p[i].c[a]);
        chi[a] = std::max(chi[a], p[i].c[a]);
      }
    }
  }
  void merge(const NodeBounds& o) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], o.lo[a]);
      hi[a] = std::max(hi[a], o.hi[a]);
      clo[a] = std::min(clo[a], o.clo[a]);
      chi[a] = std::max(chi[a], o.chi[a]);
    }
  }
};

struct Binning {
  int axis = 0;
  float c_lo = 0.0f, scale = 0.0f;
  int nb = 0;
};

inline Binning make_binning(const NodeBounds& nbnd, int level_bins) {
  float extent[3];
  for (int a = 0; a < 3; ++a) extent[a] = nbnd.chi[a] - nbnd.clo[a];
  Binning g;
  if (extent[1] > extent[g.axis]) g.axis = 1;  // argmax, first maximum
  if (extent[2] > extent[g.axis]) g.axis = 2;
  const float ext = extent[g.axis];
  g.c_lo = nbnd.clo[g.axis];
  g.scale = ext > 0.0f ? static_cast<float>(level_bins) / std::max(ext, FLT_MIN) : 0.0f;
  g.nb = level_bins;
  return g;
}

// .long() then clamp(0, nb - 1) of a bin coordinate, without the undefined cast of NaN or of a
// value beyond int64 (a NaN centroid lands in bin 0, as torch's cast and clamp put it).
inline int64_t bin_index(float v, int nb) {
  if (!(v >= 0.0f)) return 0;
  if (v >= static_cast<float>(nb)) return nb - 1;
  return static_cast<int64_t>(v);
}

struct BinStats {
  int64_t cnt[256];
  float box[256][6];
  explicit BinStats(int nb) {
    for (int k = 0; k < nb; ++k) {
      cnt[k] = 0;
      for (int a = 0; a < 3; ++a) {
        box[k][a] = INFINITY;
        box[k][3 + a] = -INFINITY;
      }
    }
  }
  void add(const PrimRec* p, int64_t n, const Binning& g, uint8_t* bin_of) {
    for (int64_t i = 0; i < n; ++i) {
      const float v = (p[i].c[g.axis] - g.c_lo) * g.scale;
      const int64_t k = bin_index(v, g.nb);
      bin_of[i] = static_cast<uint8_t>(k);
      cnt[k] += 1;
      for (int a = 0; a < 3; ++a) {
        box[k][a] = std::min(box[k][a], p[i].lo[a]);
        box[k][3 + a] = std::max(box[k][3 + a], p[i].hi[a]);
      }
    }
  }
  void merge(const BinStats& o, int nb) {
    for (int k = 0; k < nb; ++k) {
      cnt[k] += o.cnt[k];
      for (int a = 0; a < 3; ++a) {
        box[k][a] = std::min(box[k][a], o.box[k][a]);
        box[k][3 + a] = std::max(box[k][3 + a], o.box[k][3 + a]);
      }
    }
  }
};

struct SplitChoice {
  bool make_leaf, can_split;
  int best_bin;
};

SplitChoice choose_split(const NodeBounds& nbnd, const BinStats& bs, int nb, int64_t n, int leaf_size,
                         float traversal_cost) {
  float area_l[256], area_r[256];
  int64_t cum_l[256];
  {
    float rlo[3] = {INFINITY, INFINITY, INFINITY}, rhi[3] = {-INFINITY, -INFINITY, -INFINITY};
    int64_t c = 0;
    for (int k = 0; k < nb; ++k) {
      for (int a = 0; a < 3; ++a) {
        rlo[a] = std::min(rlo[a], bs.box[k][a]);
        rhi[a] = std::max(rhi[a], bs.box[k][3 + a]);
      }
      area_l[k] = box_area(rlo, rhi);
      c += bs.cnt[k];
      cum_l[k] = c;
    }
  }
  {
    float rlo[3] = {INFINITY, INFINITY, INFINITY}, rhi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int k = nb - 1; k >= 0; --k) {
      for (int a = 0; a < 3; ++a) {
        rlo[a] = std::min(rlo[a], bs.box[k][a]);
        rhi[a] = std::max(rhi[a], bs.box[k][3 + a]);
      }
      area_r[k] = box_area(rlo, rhi);
    }
  }
  const int64_t total = cum_l[nb - 1];
  float best_cost = INFINITY;
  int best_bin = 0;
  for (int k = 0; k + 1 < nb; ++k) {
    const int64_t nl = cum_l[k];
    const int64_t nr = total - cum_l[k + 1] + bs.cnt[k + 1];
    float cost = INFINITY;
    if (nl > 0 && nr > 0) {
      const float a = static_cast<float>(nl) * area_l[k];
      const float c = static_cast<float>(nr) * area_r[k + 1];
      cost = a + c;
    }
    if (k == 0 || cost < best_cost) {  // min over the row, first minimum
      best_cost = cost;
      best_bin = k;
    }
  }
  SplitChoice out;
  out.can_split = std::isfinite(best_cost);
  out.best_bin = out.can_split ? best_bin : 0;  // "better = cost < inf": unsplittable keeps bin 0
  const float split_cost = traversal_cost + best_cost / std::max(box_area(nbnd.lo, nbnd.hi), FLT_MIN);
  const bool small = n <= leaf_size;
  out.make_leaf = (n == 1) || (small && (!out.can_split || static_cast<float>(n) <= split_cost));
  return out;
}

inline bool goes_right(const SplitChoice& sc, uint8_t bin, int64_t i, int64_t n) {
  return sc.can_split ? (bin > sc.best_bin) : (i >= n / 2);
}

inline void write_bounds(BuildOut& out, int64_t id, const NodeBounds& nbnd) {
  float* b = out.bounds + id * 6;
  for (int a = 0; a < 3; ++a) {
    b[a] = nbnd.lo[a];
    b[3 + a] = nbnd.hi[a];
  }
}

// One node, on the calling thread: bounds, the SAH split and the stable partition of its records
// from `src` into `dst`. Returns the left count, or -1 when the node becomes a leaf.
int64_t process_node(const OpenNode& node, const PrimRec* src, PrimRec* dst, int level_bins, int leaf_size,
                     float traversal_cost, BuildOut& out, std::vector<uint8_t>& bin_of) {
  const PrimRec* p = src + node.start;
  const int64_t n = node.count;
  NodeBounds nbnd;
  nbnd.add(p, n);
  write_bounds(out, node.id, nbnd);
  const Binning g = make_binning(nbnd, level_bins);
  if (static_cast<int64_t>(bin_of.size()) < n) bin_of.resize(n);
  BinStats bs(g.nb);
  bs.add(p, n, g, bin_of.data());
  const SplitChoice sc = choose_split(nbnd, bs, g.nb, n, leaf_size, traversal_cost);
  if (sc.make_leaf) {
    out.first[node.id] = node.start;
    out.count[node.id] = n;
    std::memcpy(dst + node.start, p, sizeof(PrimRec) * n);
    return -1;
  }
  int64_t n_left = 0;
  for (int64_t i = 0; i < n; ++i) n_left += goes_right(sc, bin_of[i], i, n) ? 0 : 1;
  PrimRec* d = dst + node.start;
  int64_t li = 0, ri = n_left;
  for (int64_t i = 0; i < n; ++i) {
    if (goes_right(sc, bin_of[i], i, n)) {
      d[ri++] = p[i];
    } else {
      d[li++] = p[i];
    }
  }
  return n_left;
}

// The same for one large node, each phase split over `threads` in contiguous blocks; the stable
// partition writes each block's left and right records at offsets from the blocks before it.
int64_t process_large_node(const OpenNode& node, const PrimRec* src, PrimRec* dst, int level_bins, int leaf_size,
                           float traversal_cost, BuildOut& out, std::vector<uint8_t>& bin_of, int threads) {
  const PrimRec* p = src + node.start;
  const int64_t n = node.count;
  const int64_t blocks = std::max(1, threads) * 4;
  auto lo_of = [&](int64_t b) { return b * n / blocks; };
  std::vector<NodeBounds> part_bounds(blocks);
  parallel_for(blocks, threads, [&](int64_t b) { part_bounds[b].add(p + lo_of(b), lo_of(b + 1) - lo_of(b)); });
  NodeBounds nbnd;
  for (const auto& pb : part_bounds) nbnd.merge(pb);
  write_bounds(out, node.id, nbnd);
  const Binning g = make_binning(nbnd, level_bins);
  if (static_cast<int64_t>(bin_of.size()) < n) bin_of.resize(n);
  std::vector<BinStats> part_bins(blocks, BinStats(g.nb));
  parallel_for(blocks, threads, [&](int64_t b) {
    part_bins[b].add(p + lo_of(b), lo_of(b + 1) - lo_of(b), g, bin_of.data() + lo_of(b));
  });
  BinStats bs(g.nb);
  for (const auto& pb : part_bins) bs.merge(pb, g.nb);
  const SplitChoice sc = choose_split(nbnd, bs, g.nb, n, leaf_size, traversal_cost);
  if (sc.make_leaf) {
    out.first[node.id] = node.start;
    out.count[node.id] = n;
    std::memcpy(dst + node.start, p, sizeof(PrimRec) * n);
    return -1;
  }
  std::vector<int64_t> left_of(blocks + 1, 0);
  for (int64_t b = 0; b < blocks; ++b) {
    int64_t l = 0;
    if (sc.can_split) {
      for (int k = 0; k <= sc.best_bin; ++k) l += part_bins[b].cnt[k];
    } else {
      l = std::max<int64_t>(0, std::min(lo_of(b + 1), n / 2) - lo_of(b));
    }
    left_of[b + 1] = left_of[b] + l;
  }
  const int64_t n_left = left_of[blocks];
  PrimRec* d = dst + node.start;
  parallel_for(blocks, threads, [&](int64_t b) {
    int64_t li = left_of[b], ri = n_left + (lo_of(b) - left_of[b]);
    for (int64_t i = lo_of(b); i < lo_of(b + 1); ++i) {
      if (goes_right(sc, bin_of[i], i, n)) {
        d[ri++] = p[i];
      } else {
        d[li++] = p[i];
      }
    }
  });
  return n_left;
}

// ------------------------------------------------------------------------------------------------
// Wide nodes.

template <int W>
struct alignas(64) WideNode {
  float lo[3][W];
  float hi[3][W];
  int32_t child[W];  // >= 0: wide node index; < 0: leaf, ~code = (first << 4) | (count - 1)
};
static_assert(sizeof(WideNode<2>) == 64, "BVH2 node layout");
static_assert(sizeof(WideNode<4>) == 128, "BVH4 node layout");
static_assert(sizeof(WideNode<8>) == 256, "BVH8 node layout");

inline int32_t leaf_code(int64_t first, int64_t count) { return ~static_cast<int32_t>((first << 4) | (count - 1)); }
inline void leaf_range(int32_t code, int64_t& first, int64_t& count) {
  const uint32_t v = static_cast<uint32_t>(~code);
  first = v >> 4;
  count = (v & 15u) + 1;
}

template <int W>
struct Collapser {
  const float* bounds;
  const int64_t* first;
  const int64_t* count;
  WideNode<W>* nodes;
  int64_t used = 0;
  int max_depth = 0;

  static float area(const float* b) { return box_area(b, b + 3); }

  // Makes the wide node for binary internal node `b`; returns its index.
  int64_t make(int64_t b, int depth) {
    max_depth = std::max(max_depth, depth);
    int64_t kids[W];
    int nk = 2;
    kids[0] = first[b];
    kids[1] = first[b] + 1;
    while (nk < W) {
      int pick = -1;
      float best = -1.0f;
      for (int i = 0; i < nk; ++i) {
        if (count[kids[i]] == 0) {
          float a = area(bounds + kids[i] * 6);
          if (a > best) {
            best = a;
            pick = i;
          }
        }
      }
      if (pick < 0) break;
      const int64_t c = kids[pick];
      for (int i = nk; i > pick + 1; --i) kids[i] = kids[i - 1];
      kids[pick] = first[c];
      kids[pick + 1] = first[c] + 1;
      ++nk;
    }
    const int64_t me = used++;
    if (nodes != nullptr) {
      WideNode<W>& node = nodes[me];
      for (int i = 0; i < W; ++i) {
        for (int a = 0; a < 3; ++a) {
          node.lo[a][i] = INFINITY;
          node.hi[a][i] = -INFINITY;
        }
        node.child[i] = leaf_code(0, 1);
      }
      for (int i = 0; i < nk; ++i) {
        const float* bb = bounds + kids[i] * 6;
        for (int a = 0; a < 3; ++a) {
          node.lo[a][i] = bb[a];
          node.hi[a][i] = bb[3 + a];
        }
      }
    }
    for (int i = 0; i < nk; ++i) {
      const int64_t c = kids[i];
      const int32_t code = count[c] > 0 ? leaf_code(first[c], count[c]) : static_cast<int32_t>(make(c, depth + 1));
      if (nodes != nullptr) nodes[me].child[i] = code;  // `nodes` never moves: it is sized by a counting pass
    }
    return me;
  }
};

// ------------------------------------------------------------------------------------------------
// Traversal.

struct RayC {
  float o[3], d[3], inv[3];
  float sx, sy, sz;
  int kx, ky, kz;
  float tmin, tmax;
  int near_sel[3];  // 0: the lo plane is the near one (inv >= 0), 1: hi
};

inline void setup_ray(RayC& r, const float* o, const float* d, float tmin, float tmax) {
  for (int a = 0; a < 3; ++a) {
    r.o[a] = o[a];
    r.d[a] = d[a];
    float inv = 1.0f / d[a];
    inv = std::min(std::max(inv, -FLT_MAX), FLT_MAX);  // safe_reciprocal
    r.inv[a] = inv;
    r.near_sel[a] = inv >= 0.0f ? 0 : 1;
  }
  const float ax = std::fabs(d[0]), ay = std::fabs(d[1]), az = std::fabs(d[2]);
  int kz = 0;  // argmax |d|, first maximum
  if (ay > ax) kz = 1;
  if (az > (kz == 0 ? ax : ay)) kz = 2;
  r.kz = kz;
  r.kx = (kz + 1) % 3;
  r.ky = (r.kx + 1) % 3;
  const float dz = d[kz];
  r.sz = 1.0f / dz;
  r.sx = -d[r.kx] * r.sz;
  r.sy = -d[r.ky] * r.sz;
  r.tmin = tmin;
  r.tmax = tmax;
}

// Watertight test (torchrt.geometry.triangles.intersect_triangles) against the open (tmin, tmax).
inline bool hit_triangle(const RayC& r, const float* v, float& t_out, float& b1_out, float& b2_out) {
  float x[3], y[3], az[3];
  for (int i = 0; i < 3; ++i) {
    const float a[3] = {v[3 * i + 0] - r.o[0], v[3 * i + 1] - r.o[1], v[3 * i + 2] - r.o[2]};
    // The shear rows hold one 1 (or Sz), one S and one zero; torch's sum from +0 makes -0 into +0.
    x[i] = (a[r.kx] + a[r.kz] * r.sx) + 0.0f;
    y[i] = (a[r.ky] + a[r.kz] * r.sy) + 0.0f;
    az[i] = a[r.kz];
  }
  const double X0 = x[0], Y0 = y[0], X1 = x[1], Y1 = y[1], X2 = x[2], Y2 = y[2];
  const double e0 = X1 * Y2 - Y1 * X2;
  const double e1 = X2 * Y0 - Y2 * X0;
  const double e2 = X0 * Y1 - Y0 * X1;
  // Non-short-circuit operators: one well-predicted branch instead of six.
  const bool neg = (e0 < 0) | (e1 < 0) | (e2 < 0);
  const bool pos = (e0 > 0) | (e1 > 0) | (e2 > 0);
  const double det = e0 + e1 + e2;
  if ((neg & pos) | (det == 0)) return false;
  const float z[3] = {az[0] * r.sz + 0.0f, az[1] * r.sz + 0.0f, az[2] * r.sz + 0.0f};
  const double t_scaled = e0 * static_cast<double>(z[0]) + e1 * static_cast<double>(z[1]) + e2 * static_cast<double>(z[2]);
  const double inv_det = 1.0 / det;
  const float t = static_cast<float>(t_scaled * inv_det);
  if (!(t > r.tmin && t < r.tmax)) return false;
  const float max_zt = std::max(std::max(std::fabs(z[0]), std::fabs(z[1])), std::fabs(z[2]));
  const float max_xt = std::max(std::max(std::fabs(x[0]), std::fabs(x[1])), std::fabs(x[2]));
  const float max_yt = std::max(std::max(std::fabs(y[0]), std::fabs(y[1])), std::fabs(y[2]));
  const float delta_z = kG3 * max_zt;
  const float delta_x = kG5 * (max_xt + max_zt);
  const float delta_y = kG5 * (max_yt + max_zt);
  const float delta_e = 2.0f * (kG2 * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt);
  const float max_e = static_cast<float>(std::max(std::max(std::fabs(e0), std::fabs(e1)), std::fabs(e2)));
  const float delta_t =
      3.0f * (kG3 * max_e * max_zt + delta_e * max_zt + delta_z * max_e) * static_cast<float>(std::fabs(inv_det));
  if (!(t > delta_t)) return false;
  t_out = t;
  b1_out = static_cast<float>(e1 * inv_det);
  b2_out = static_cast<float>(e2 * inv_det);
  return true;
}

// torchrt.geometry.spheres.intersect_spheres against the open (tmin, tmax).
inline bool hit_sphere(const RayC& r, const float* s, float& t_out) {
  const float f0 = r.o[0] - s[0], f1 = r.o[1] - s[1], f2 = r.o[2] - s[2];
  const float radius = s[3];
  const float a = sum3(r.d[0] * r.d[0], r.d[1] * r.d[1], r.d[2] * r.d[2]);
  const float beta = sum3(f0 * r.d[0], f1 * r.d[1], f2 * r.d[2]);
  const float safe_a = a > 0.0f ? a : 1.0f;
  const float q_ = beta / safe_a;
  const float c0 = f0 - q_ * r.d[0], c1 = f1 - q_ * r.d[1], c2 = f2 - q_ * r.d[2];
  const float r2 = radius * radius;
  const float disc = safe_a * (r2 - sum3(c0 * c0, c1 * c1, c2 * c2));
  const float c = sum3(f0 * f0, f1 * f1, f2 * f2) - r2;
  const float root = std::sqrt(disc < 0.0f ? 0.0f : disc);
  const float q = -(beta + std::copysign(root, beta));
  const float ta = q == 0.0f ? 0.0f : c / q;
  const float tb = q / safe_a;
  const float t0 = std::min(ta, tb), t1 = std::max(ta, tb);
  const bool ok = disc >= 0.0f && a > 0.0f;
  if (!ok) return false;
  if (t0 > r.tmin && t0 < r.tmax) {
    t_out = t0;
    return true;
  }
  if (t1 > r.tmin && t1 < r.tmax) {
    t_out = t1;
    return true;
  }
  return false;
}

const float kZero3[3] = {0.0f, 0.0f, 0.0f};
const float kOne3[3] = {1.0f, 1.0f, 1.0f};

struct Scene {
  const void* nodes;
  int width;
  int32_t root;  // root code; a leaf code when the binary root is a leaf
  const float* root_box;
  const float* prims;   // (P,9) leaf order
  const int64_t* kind;  // (P,) 0 triangle, 1 sphere
  const int64_t* ids;   // (P,) scene primitive id
  bool has_spheres;
  int stack_size;
  int interleave;  // rays in flight per thread: 1 (one after another), 4 or 8
  bool near_first;  // closest hit: visit hit children nearest first (else in node order; same results)
};

// Slab test (torchrt.geometry.bounds.slab_test) of one box: entry distance, or +inf when missed.
inline float slab_near(const RayC& r, const float* lo, const float* hi, float far_limit, bool& hit) {
  float nr = -INFINITY, fr = INFINITY;
  for (int a = 0; a < 3; ++a) {
    const float t0 = (lo[a] - r.o[a]) * r.inv[a];
    const float t1 = (hi[a] - r.o[a]) * r.inv[a];
    nr = std::max(nr, std::min(t0, t1));
    fr = std::min(fr, std::max(t0, t1));
  }
  fr = fr * kFarScale;
  nr = std::max(nr, r.tmin);
  fr = std::min(fr, far_limit);
  hit = nr <= fr;
  return nr;
}

template <int W>
inline int test_children(const WideNode<W>& node, const RayC& r, float far_limit, float near_out[W]) {
  int mask = 0;
  float tn[3][W], tf[3][W];
  for (int a = 0; a < 3; ++a) {
    const float* np = r.near_sel[a] ? node.hi[a] : node.lo[a];
    const float* fp = r.near_sel[a] ? node.lo[a] : node.hi[a];
    const float oa = r.o[a], ia = r.inv[a];
    for (int i = 0; i < W; ++i) {
      tn[a][i] = (np[i] - oa) * ia;
      tf[a][i] = (fp[i] - oa) * ia;
    }
  }
  for (int i = 0; i < W; ++i) {
    float nr = std::max(std::max(tn[0][i], tn[1][i]), tn[2][i]);
    float fr = std::min(std::min(tf[0][i], tf[1][i]), tf[2][i]) * kFarScale;
    nr = std::max(nr, r.tmin);
    fr = std::min(fr, far_limit);
    near_out[i] = nr;
    mask |= (nr <= fr) ? (1 << i) : 0;
  }
  return mask;
}

#if defined(__AVX__)
// The same slab arithmetic as above, eight children at once (sub, then mul: no FMA).
template <>
inline int test_children<8>(const WideNode<8>& node, const RayC& r, float far_limit, float near_out[8]) {
  __m256 nr = _mm256_set1_ps(r.tmin);
  __m256 fr = _mm256_set1_ps(INFINITY);
  for (int a = 0; a < 3; ++a) {
    const float* np = r.near_sel[a] ? node.hi[a] : node.lo[a];
    const float* fp = r.near_sel[a] ? node.lo[a] : node.hi[a];
    const __m256 o = _mm256_set1_ps(r.o[a]);
    const __m256 inv = _mm256_set1_ps(r.inv[a]);
    const __m256 tn = _mm256_mul_ps(_mm256_sub_ps(_mm256_loadu_ps(np), o), inv);
    const __m256 tf = _mm256_mul_ps(_mm256_sub_ps(_mm256_loadu_ps(fp), o), inv);
    nr = _mm256_max_ps(nr, tn);
    fr = _mm256_min_ps(fr, tf);
  }
  fr = _mm256_min_ps(_mm256_mul_ps(fr, _mm256_set1_ps(kFarScale)), _mm256_set1_ps(far_limit));
  _mm256_storeu_ps(near_out, nr);
  return _mm256_movemask_ps(_mm256_cmp_ps(nr, fr, _CMP_LE_OQ));
}
#endif
#if defined(__SSE__)
template <>
inline int test_children<4>(const WideNode<4>& node, const RayC& r, float far_limit, float near_out[4]) {
  __m128 nr = _mm_set1_ps(r.tmin);
  __m128 fr = _mm_set1_ps(INFINITY);
  for (int a = 0; a < 3; ++a) {
    const float* np = r.near_sel[a] ? node.hi[a] : node.lo[a];
    const float* fp = r.near_sel[a] ? node.lo[a] : node.hi[a];
    const __m128 o = _mm_set1_ps(r.o[a]);
    const __m128 inv = _mm_set1_ps(r.inv[a]);
    nr = _mm_max_ps(nr, _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(np), o), inv));
    fr = _mm_min_ps(fr, _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(fp), o), inv));
  }
  fr = _mm_min_ps(_mm_mul_ps(fr, _mm_set1_ps(kFarScale)), _mm_set1_ps(far_limit));
  _mm_storeu_ps(near_out, nr);
  return _mm_movemask_ps(_mm_cmple_ps(nr, fr));
}
#endif

template <int W>
inline void prefetch_node(const WideNode<W>* n) {
  const char* p = reinterpret_cast<const char*>(n);
  for (size_t off = 0; off < sizeof(WideNode<W>); off += 64) __builtin_prefetch(p + off);
}

struct Best {
  float t, k, u, v;
  int64_t id;
};

// Tests the primitives of one leaf; for any-hit returns true at the first hit.
template <bool ANY, bool SPHERES>
inline bool test_leaf(const Scene& s, const RayC& r, int32_t code, float leaf_near, Best& best) {
  int64_t first, count;
  leaf_range(code, first, count);
  for (int64_t j = first; j < first + count; ++j) {
    const float* pr = s.prims + j * 9;
    float t, b1 = 0.0f, b2 = 0.0f;
    bool hit;
    const bool sphere = SPHERES && s.kind[j] == 1;
    if (sphere) {
      hit = hit_sphere(r, pr, t);
    } else {
      hit = hit_triangle(r, pr, t, b1, b2);
    }
    if (!hit) continue;
    if (ANY) return true;
    const float k = std::max(t, leaf_near);
    if (k > best.k) continue;
    const int64_t id = s.ids[j];
    if (k < best.k || id < best.id) {
      best.t = t;
      best.k = k;
      best.id = id;
      best.u = b1;
      best.v = b2;
    }
  }
  return false;
}

// A ray with a non-finite origin or direction, or a zero direction, misses (Scene._prepare).
inline bool valid_ray(const float* o, const float* d) {
  bool finite = true;
  for (int a = 0; a < 3; ++a) finite = finite && std::isfinite(o[a]) && std::isfinite(d[a]);
  return finite && (d[0] != 0.0f || d[1] != 0.0f || d[2] != 0.0f);
}

struct Rays {
  const float* O;
  const float* D;
  const float* TMIN;
  const float* TMAX;
  int64_t tmin_stride, tmax_stride;  // 1, or 0 for one value shared by every ray
};

// Pushes a hit child; with `sort`, entries from `base` up stay ordered farthest first, so that
// the nearest is on top (an insertion sort of at most W entries).
inline void push_child(int32_t* st_code, float* st_near, int& sp, int base, int32_t code, float dist, bool sort) {
  int j = sp++;
  if (sort) {
    while (j > base && st_near[j - 1] < dist) {
      st_near[j] = st_near[j - 1];
      st_code[j] = st_code[j - 1];
      --j;
    }
  }
  st_near[j] = dist;
  st_code[j] = code;
}

template <int W, bool ANY, bool SPHERES>
void trace_range(const Scene& s, const Rays& rays, int64_t begin, int64_t end, float* out_t, int64_t* out_id,
                 float* out_uv, uint8_t* out_occ) {
  const WideNode<W>* nodes = static_cast<const WideNode<W>*>(s.nodes);
  // Separate code and distance stacks: 4-byte stores and loads (no store-forwarding stalls).
  std::vector<int32_t> code_buf(static_cast<size_t>(s.stack_size));
  std::vector<float> near_buf(static_cast<size_t>(s.stack_size));
  int32_t* st_code = code_buf.data();
  float* st_near = near_buf.data();
  for (int64_t i = begin; i < end; ++i) {
    const float* o = rays.O + 3 * i;
    const float* d = rays.D + 3 * i;
    const bool valid = valid_ray(o, d);
    RayC r;
    setup_ray(r, valid ? o : kZero3, valid ? d : kOne3, rays.TMIN[i * rays.tmin_stride],
              valid ? rays.TMAX[i * rays.tmax_stride] : -1.0f);
    Best best{INFINITY, r.tmax, 0.0f, 0.0f, INT64_MAX};
    bool occluded = false;
    if (r.tmax > r.tmin) {
      if (s.root < 0) {
        bool unused;
        const float nr = slab_near(r, s.root_box, s.root_box + 3, r.tmax, unused);
        occluded = test_leaf<ANY, SPHERES>(s, r, s.root, nr, best);
      } else {
        int sp = 0;
        int32_t cur = s.root;
        float cur_near = -INFINITY;
        for (;;) {
          if (cur >= 0) {
            const WideNode<W>& node = nodes[cur];
            float nr[W];
            int mask = test_children<W>(node, r, best.k, nr);
            if (mask != 0) {
              int c = __builtin_ctz(mask);
              mask &= mask - 1;
              if (mask == 0) {  // one child hit: go straight down
                cur = node.child[c];
                cur_near = nr[c];
                if (cur >= 0) prefetch_node(nodes + cur);
                continue;
              }
              const int c2 = __builtin_ctz(mask);
              if ((mask & (mask - 1)) == 0) {  // two: push the farther (selects, not branches), enter the nearer
                const bool second_first = !ANY && s.near_first && nr[c2] < nr[c];
                const int n_c = second_first ? c2 : c, f_c = second_first ? c : c2;
                st_code[sp] = node.child[f_c];
                st_near[sp] = nr[f_c];
                ++sp;
                if (node.child[f_c] >= 0) prefetch_node(nodes + node.child[f_c]);
                cur = node.child[n_c];
                cur_near = nr[n_c];
                if (cur >= 0) prefetch_node(nodes + cur);
                continue;
              }
              // Several: push them all sorted (farthest deepest), then take the nearest off the top.
              const int base = sp;
              for (;;) {
                const int32_t code = node.child[c];
                if (code >= 0) prefetch_node(nodes + code);
                push_child(st_code, st_near, sp, base, code, nr[c], !ANY && s.near_first);
                if (mask == 0) break;
                c = __builtin_ctz(mask);
                mask &= mask - 1;
              }
              --sp;
              cur = st_code[sp];
              cur_near = st_near[sp];
              continue;
            }
          } else if (test_leaf<ANY, SPHERES>(s, r, cur, cur_near, best)) {
            occluded = true;
            break;
          }
          // Pop the next entry that can still hold the closest hit.
          bool found = false;
          while (sp > 0) {
            --sp;
            if (!ANY && st_near[sp] > best.k) continue;
            cur = st_code[sp];
            cur_near = st_near[sp];
            found = true;
            break;
          }
          if (!found) break;
        }
      }
    }
    if (ANY) {
      out_occ[i] = occluded ? 1 : 0;
    } else {
      const bool hit = best.id != INT64_MAX;
      out_t[i] = hit ? best.t : INFINITY;
      out_id[i] = hit ? best.id : -1;
      out_uv[2 * i] = hit ? best.u : 0.0f;
      out_uv[2 * i + 1] = hit ? best.v : 0.0f;
    }
  }
}

// Several rays in flight per thread (memory-level parallelism): each step visits one node or leaf
// of one ray and prefetches that ray's next node, then moves to the next ray, so the loads of K
// rays overlap instead of waiting one after another. Results are per ray, so identical to
// trace_range's.
template <int W, bool ANY, bool SPHERES, int K>
void trace_interleaved(const Scene& s, const Rays& rays, int64_t begin, int64_t end, float* out_t, int64_t* out_id,
                       float* out_uv, uint8_t* out_occ) {
  const WideNode<W>* nodes = static_cast<const WideNode<W>*>(s.nodes);
  struct Lane {
    RayC r;
    Best best;
    int32_t cur;
    float cur_near;
    int sp;
    int64_t ray;
    bool occluded;
  };
  const int ss = s.stack_size;
  std::vector<int32_t> code_buf(static_cast<size_t>(K) * ss);
  std::vector<float> near_buf(static_cast<size_t>(K) * ss);
  Lane lanes[K];
  bool active[K];
  int64_t next = begin;
  auto finish = [&](const Lane& L) {
    const int64_t i = L.ray;
    if (ANY) {
      out_occ[i] = L.occluded ? 1 : 0;
    } else {
      const bool hit = L.best.id != INT64_MAX;
      out_t[i] = hit ? L.best.t : INFINITY;
      out_id[i] = hit ? L.best.id : -1;
      out_uv[2 * i] = hit ? L.best.u : 0.0f;
      out_uv[2 * i + 1] = hit ? L.best.v : 0.0f;
    }
  };
  auto prefetch_cur = [&](int32_t code) {
    if (code >= 0) {
      prefetch_node(nodes + code);
    } else {
      int64_t first, count;
      leaf_range(code, first, count);
      __builtin_prefetch(s.prims + first * 9);
      __builtin_prefetch(s.prims + first * 9 + 16);
    }
  };
  // Starts the next ray that needs a traversal in lane L; false when none is left.
  auto start = [&](Lane& L) -> bool {
    while (next < end) {
      const int64_t i = next++;
      const float* o = rays.O + 3 * i;
      const float* d = rays.D + 3 * i;
      const bool valid = valid_ray(o, d);
      setup_ray(L.r, valid ? o : kZero3, valid ? d : kOne3, rays.TMIN[i * rays.tmin_stride],
                valid ? rays.TMAX[i * rays.tmax_stride] : -1.0f);
      L.best = Best{INFINITY, L.r.tmax, 0.0f, 0.0f, INT64_MAX};
      L.occluded = false;
      L.ray = i;
      if (!(L.r.tmax > L.r.tmin)) {
        finish(L);
        continue;
      }
      if (s.root < 0) {
        bool unused;
        const float nr = slab_near(L.r, s.root_box, s.root_box + 3, L.r.tmax, unused);
        L.occluded = test_leaf<ANY, SPHERES>(s, L.r, s.root, nr, L.best);
        finish(L);
        continue;
      }
      L.cur = s.root;
      L.cur_near = -INFINITY;
      L.sp = 0;
      return true;
    }
    return false;
  };
  int live = 0;
  for (int k = 0; k < K; ++k) {
    active[k] = start(lanes[k]);
    live += active[k] ? 1 : 0;
  }
  while (live > 0) {
    for (int k = 0; k < K; ++k) {
      if (!active[k]) continue;
      Lane& L = lanes[k];
      int32_t* st_code = code_buf.data() + static_cast<size_t>(k) * ss;
      float* st_near = near_buf.data() + static_cast<size_t>(k) * ss;
      bool done = false;
      bool popped = false;
      if (L.cur >= 0) {
        const WideNode<W>& node = nodes[L.cur];
        float nr[W];
        int mask = test_children<W>(node, L.r, L.best.k, nr);
        if (mask != 0) {
          int c = __builtin_ctz(mask);
          mask &= mask - 1;
          if (mask == 0) {
            L.cur = node.child[c];
            L.cur_near = nr[c];
          } else {
            const int base = L.sp;
            for (;;) {
              push_child(st_code, st_near, L.sp, base, node.child[c], nr[c], !ANY && s.near_first);
              if (mask == 0) break;
              c = __builtin_ctz(mask);
              mask &= mask - 1;
            }
            --L.sp;
            L.cur = st_code[L.sp];
            L.cur_near = st_near[L.sp];
            if (L.sp > base) prefetch_cur(st_code[L.sp - 1]);
          }
          prefetch_cur(L.cur);
          continue;
        }
        popped = true;
      } else {
        if (test_leaf<ANY, SPHERES>(s, L.r, L.cur, L.cur_near, L.best)) {
          L.occluded = true;
          done = true;
        }
        popped = !done;
      }
      if (popped) {
        done = true;
        while (L.sp > 0) {
          --L.sp;
          if (!ANY && st_near[L.sp] > L.best.k) continue;
          L.cur = st_code[L.sp];
          L.cur_near = st_near[L.sp];
          prefetch_cur(L.cur);
          done = false;
          break;
        }
      }
      if (done) {
        finish(L);
        active[k] = start(L);
        if (!active[k]) --live;
      }
    }
  }
}

template <bool ANY, bool SPHERES>
void dispatch_width(const Scene& s, const Rays& rays, int64_t b, int64_t e, float* t, int64_t* id, float* uv,
                    uint8_t* occ) {
  if (s.width == 8) {
    if (s.interleave >= 8) {
      trace_interleaved<8, ANY, SPHERES, 8>(s, rays, b, e, t, id, uv, occ);
    } else if (s.interleave >= 4) {
      trace_interleaved<8, ANY, SPHERES, 4>(s, rays, b, e, t, id, uv, occ);
    } else {
      trace_range<8, ANY, SPHERES>(s, rays, b, e, t, id, uv, occ);
    }
  } else if (s.width == 4) {
    if (s.interleave >= 4) {
      trace_interleaved<4, ANY, SPHERES, 8>(s, rays, b, e, t, id, uv, occ);
    } else {
      trace_range<4, ANY, SPHERES>(s, rays, b, e, t, id, uv, occ);
    }
  } else if (s.interleave >= 4) {
    trace_interleaved<2, ANY, SPHERES, 8>(s, rays, b, e, t, id, uv, occ);
  } else {
    trace_range<2, ANY, SPHERES>(s, rays, b, e, t, id, uv, occ);
  }
}

}  // namespace

// ------------------------------------------------------------------------------------------------
// C ABI.

namespace {

int64_t build_bvh(const float* lo, const float* hi, int64_t P, int leaf_size, int bins, float traversal_cost,
                  float* out_bounds, int64_t* out_first, int64_t* out_count, int64_t* out_order, int64_t* out_depth,
                  int threads) {
  if (P <= 0) return 0;
  trt::require(leaf_size >= 1 && leaf_size <= 16, "trt_build_bvh: leaf_size must be in 1..16");
  trt::require(bins >= 2 && bins <= 256, "trt_build_bvh: bins must be in 2..256");
  trt::require(P <= (int64_t(1) << 40), "trt_build_bvh: more than 2^40 primitives");
  std::vector<PrimRec> a(P), b(P);
  const int64_t fill_blocks = std::max(1, threads) * 4;
  parallel_for(fill_blocks, P > 65536 ? threads : 1, [&](int64_t blk) {
    for (int64_t i = blk * P / fill_blocks; i < (blk + 1) * P / fill_blocks; ++i) {
      for (int k = 0; k < 3; ++k) {
        a[i].lo[k] = lo[3 * i + k];
        a[i].hi[k] = hi[3 * i + k];
        a[i].c[k] = 0.5f * (lo[3 * i + k] + hi[3 * i + k]);
      }
      a[i].id = i;
    }
  });
  const int64_t max_nodes = 2 * P - 1;
  std::memset(out_first, 0, sizeof(int64_t) * max_nodes);
  std::memset(out_count, 0, sizeof(int64_t) * max_nodes);
  BuildOut out{out_bounds, out_first, out_count};
  std::vector<OpenNode> level{{0, P, 0}}, next_level;
  int64_t next_id = 1;
  int64_t depth = 0;
  PrimRec* src = a.data();
  PrimRec* dst = b.data();
  std::vector<uint8_t> big_bins;
  // Nodes at least this large run one at a time with their phases split over the threads.
  const int64_t large = threads > 1 ? std::max<int64_t>(P / (4 * threads), 32768) : INT64_MAX;
  while (!level.empty()) {
    ++depth;
    const int64_t k = static_cast<int64_t>(level.size());
    int64_t total = 0;
    for (const auto& nd : level) total += nd.count;
    const int64_t avg = (total + k - 1) / k;
    const int level_bins = static_cast<int>(std::min<int64_t>(bins, std::max<int64_t>(4, 2 * avg)));
    std::vector<int64_t> n_left(k, -2);
    std::vector<int64_t> rest;
    for (int64_t j = 0; j < k; ++j) {
      if (level[j].count >= large) {
        n_left[j] = process_large_node(level[j], src, dst, level_bins, leaf_size, traversal_cost, out, big_bins,
                                       threads);
      } else {
        rest.push_back(j);
      }
    }
    // The other nodes are independent: contiguous blocks of them per thread.
    const int64_t r = static_cast<int64_t>(rest.size());
    const int64_t blocks = std::min<int64_t>(r, std::max(1, threads) * 8);
    parallel_for(blocks, total > 4096 ? threads : 1, [&](int64_t blk) {
      std::vector<uint8_t> bin_of;
      for (int64_t q = blk * r / blocks; q < (blk + 1) * r / blocks; ++q) {
        const int64_t j = rest[q];
        n_left[j] = process_node(level[j], src, dst, level_bins, leaf_size, traversal_cost, out, bin_of);
      }
    });
    next_level.clear();
    for (int64_t j = 0; j < k; ++j) {
      if (n_left[j] < 0) continue;
      const OpenNode& nd = level[j];
      const int64_t child = next_id;
      next_id += 2;
      out_first[nd.id] = child;
      out_count[nd.id] = 0;
      next_level.push_back({nd.start, n_left[j], child});
      next_level.push_back({nd.start + n_left[j], nd.count - n_left[j], child + 1});
    }
    // Leaves were copied into dst too, so dst now holds every primitive in its current place.
    std::swap(src, dst);
    level.swap(next_level);
  }
  for (int64_t i = 0; i < P; ++i) out_order[i] = src[i].id;
  // The trailing empty box pads the last child gather of the tensor traversal.
  float* pad = out_bounds + next_id * 6;
  for (int k = 0; k < 3; ++k) {
    pad[k] = INFINITY;
    pad[3 + k] = -INFINITY;
  }
  *out_depth = depth;
  return next_id;
}

}  // namespace

// Builds the binary BVH over P primitive boxes exactly as build_bvh(axes="longest") does.
// Outputs: bounds ((2P-1)+1) x 6, first and count (2P-1), order (P), depth, and the node count.
TRT_API int trt_build_bvh(const float* lo, const float* hi, int64_t P, int leaf_size, int bins, float traversal_cost,
                          float* out_bounds, int64_t* out_first, int64_t* out_count, int64_t* out_order,
                          int64_t* out_depth, int64_t* out_nodes, int threads) {
  TRT_GUARD({
    *out_nodes = build_bvh(lo, hi, P, leaf_size, bins, traversal_cost, out_bounds, out_first, out_count, out_order,
                           out_depth, threads);
  })
}

namespace {

int64_t collapse(const float* bounds, const int64_t* first, const int64_t* count, int64_t M, int width,
                 void* out_nodes, int64_t* out_depth) {
  if (M <= 1 || count[0] > 0) {  // a leaf root, or an empty tree
    *out_depth = 0;
    return 0;
  }
  trt::require(width == 2 || width == 4 || width == 8, "trt_collapse: width must be 2, 4 or 8");
  for (int64_t i = 0; i < M; ++i) {
    if (count[i] > 0 && (first[i] + count[i] > (int64_t(1) << 27) || count[i] > 16)) return -1;
    trt::require(count[i] > 0 || (first[i] > 0 && first[i] + 1 < M), "trt_collapse: a child index is out of range");
  }
  if (width == 8) {
    Collapser<8> c{bounds, first, count, static_cast<WideNode<8>*>(out_nodes)};
    c.make(0, 1);
    *out_depth = c.max_depth;
    return c.used;
  }
  if (width == 2) {
    Collapser<2> c{bounds, first, count, static_cast<WideNode<2>*>(out_nodes)};
    c.make(0, 1);
    *out_depth = c.max_depth;
    return c.used;
  }
  Collapser<4> c{bounds, first, count, static_cast<WideNode<4>*>(out_nodes)};
  c.make(0, 1);
  *out_depth = c.max_depth;
  return c.used;
}

}  // namespace

// Collapses a binary BVH (internal root) into width-2, 4 or 8 nodes of 64, 128 or 256 bytes; with
// `out_nodes` null it only counts them (the caller then allocates exactly that many). Writes the
// node count (-1 when a leaf would not fit the 28-bit slot encoding) and the wide depth.
TRT_API int trt_collapse(const float* bounds, const int64_t* first, const int64_t* count, int64_t M, int width,
                         void* out_nodes, int64_t* out_depth, int64_t* out_used) {
  TRT_GUARD({ *out_used = collapse(bounds, first, count, M, width, out_nodes, out_depth); })
}

namespace {

void trace(const void* nodes, int width, int32_t root, const float* root_box, const float* prims, const int64_t* kind,
           const int64_t* ids, int has_spheres, int stack_size, const float* O, const float* D, const float* TMIN,
           int64_t tmin_stride, const float* TMAX, int64_t tmax_stride, int64_t N, int any_hit, int interleave,
           int near_first, float* out_t, int64_t* out_id, float* out_uv, uint8_t* out_occ, int threads) {
  if (N <= 0) return;
  trt::require(width == 2 || width == 4 || width == 8, "trt_trace: width must be 2, 4 or 8");
  trt::require(stack_size > 0 && stack_size < (1 << 20), "trt_trace: stack size out of range");
  Scene s{nodes, width, root, root_box, prims, kind, ids, has_spheres != 0, stack_size, interleave, near_first != 0};
  Rays rays{O, D, TMIN, TMAX, tmin_stride, tmax_stride};
  const int64_t chunk = 256;
  const int64_t chunks = (N + chunk - 1) / chunk;
  std::function<void(int64_t)> fn = [&](int64_t c) {
    const int64_t b = c * chunk, e = std::min(N, b + chunk);
    if (any_hit) {
      if (s.has_spheres) {
        dispatch_width<true, true>(s, rays, b, e, out_t, out_id, out_uv, out_occ);
      } else {
        dispatch_width<true, false>(s, rays, b, e, out_t, out_id, out_uv, out_occ);
      }
    } else if (s.has_spheres) {
      dispatch_width<false, true>(s, rays, b, e, out_t, out_id, out_uv, out_occ);
    } else {
      dispatch_width<false, false>(s, rays, b, e, out_t, out_id, out_uv, out_occ);
    }
  };
  parallel_for(chunks, N >= 2 * chunk ? threads : 1, fn);
}

}  // namespace

namespace trt {
namespace rays {

void trace_batch(const TrtAccel& a, const float* origin, const float* direction, const float* tmin,
                 int64_t tmin_stride, const float* tmax, int64_t tmax_stride, int64_t n, bool any, float* t,
                 int64_t* id, float* uv, uint8_t* occ) {
  if (n <= 0) return;
  if (a.num_prims == 0) {  // an empty scene: every ray misses
    for (int64_t i = 0; i < n; ++i) {
      if (any) {
        occ[i] = 0;
      } else {
        t[i] = INFINITY, id[i] = -1, uv[2 * i] = 0.0f, uv[2 * i + 1] = 0.0f;
      }
    }
    return;
  }
  const Scene s{a.nodes,         a.width,         a.root,          a.root_box,     a.prims,           a.kind,
                a.ids,           a.has_spheres != 0, a.stack_size, a.interleave,   a.near_first != 0};
  const Rays rays{origin, direction, tmin, tmax, tmin_stride, tmax_stride};
  if (any) {
    if (s.has_spheres) {
      dispatch_width<true, true>(s, rays, 0, n, t, id, uv, occ);
    } else {
      dispatch_width<true, false>(s, rays, 0, n, t, id, uv, occ);
    }
  } else if (s.has_spheres) {
    dispatch_width<false, true>(s, rays, 0, n, t, id, uv, occ);
  } else {
    dispatch_width<false, false>(s, rays, 0, n, t, id, uv, occ);
  }
}

}  // namespace rays
}  // namespace trt

// Closest hit (any_hit == 0: t, prim id, uv) or occlusion (any_hit == 1: occ) of N rays; t_min and
// t_max hold N values, or one (stride 0) shared by every ray. `interleave` rays are in flight per
// thread (1, 4 or 8) and `near_first` orders the children of closest-hit queries; the results
// depend on neither.
TRT_API int trt_trace(const void* nodes, int width, int32_t root, const float* root_box, const float* prims,
                      const int64_t* kind, const int64_t* ids, int has_spheres, int stack_size, const float* O,
                      const float* D, const float* TMIN, int64_t tmin_stride, const float* TMAX, int64_t tmax_stride,
                      int64_t N, int any_hit, int interleave, int near_first, float* out_t, int64_t* out_id,
                      float* out_uv, uint8_t* out_occ, int threads) {
  TRT_GUARD({ trace(nodes, width, root, root_box, prims, kind, ids, has_spheres, stack_size, O, D, TMIN, tmin_stride,
                    TMAX, tmax_stride, N, any_hit, interleave, near_first, out_t, out_id, out_uv, out_occ, threads); })
}
