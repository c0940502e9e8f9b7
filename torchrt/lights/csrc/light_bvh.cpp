// Light BVH queries on the CPU: stochastic descent, the pmf of a light, and adaptive tree splitting.
//
// The same computations as torchrt/lights/light_bvh (tree.py, split.py, importance.py), lane by
// lane instead of level by level: that tensor code stays the reference and the path on other
// devices, and tests/lights/test_light_bvh_native.py holds the two together. The tree is the
// flattened LightBVH: a (M,13) float64 feature table per node (centre, bounding radius, cone axis,
// cos and sin theta_o, cos theta_e, power, two-sided flag, squared distance clamp), first child
// (-1 at leaves; the second child follows it) and parent (-1 at the root), and for splitting the
// mean and variance of the lights' powers under every node.
//
// References: pbrt-v4 LightBounds::Importance, BVHLightSampler::Sample and ::PDF; A. Conty
// Estevez and C. Kulla, "Importance Sampling of Many Lights with Adaptive Tree Splitting" (2018),
// eqs. 8-10 for the splitting error.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "light_bvh.h"
#include "shared.h"

namespace trt {
namespace lbvh {

namespace {
inline double clamp_min(double x, double lo) { return x < lo ? lo : x; }  // NaN stays NaN, as torch.clamp
}  // namespace

// importance.py _importance: pbrt-v4's LightBounds::Importance of one node at (p, n).
double importance(const double* f, const double* p, const double* n) {
  const double v0 = p[0] - f[0], v1 = p[1] - f[1], v2 = p[2] - f[2];
  const double dist2 = sum3(v0 * v0, v1 * v1, v2 * v2);
  const double r2 = f[3] * f[3];
  const double len = clamp_min(std::sqrt(dist2), 1e-300);
  const double w0 = v0 / len, w1 = v1 / len, w2 = v2 / len;
  double cos_w = sum3(f[4] * w0, f[5] * w1, f[6] * w2);
  if (f[11] > 0.5) cos_w = std::fabs(cos_w);
  cos_w = std::min(std::max(cos_w, -1.0), 1.0);
  const double sin_w = std::sqrt(clamp_min(1 - cos_w * cos_w, 0.0));
  const bool inside = dist2 <= r2;
  const double cos_b = inside ? -1.0 : std::sqrt(clamp_min(1 - r2 / clamp_min(dist2, 1e-300), 0.0));
  const double sin_b = std::sqrt(clamp_min(1 - cos_b * cos_b, 0.0));
  const double cos_o = f[7], sin_o = f[8];
  const bool past_o = cos_w <= cos_o;
  const double cos_x = past_o ? cos_w * cos_o + sin_w * sin_o : 1.0;
  const double sin_x = past_o ? sin_w * cos_o - cos_w * sin_o : 0.0;
  const double cos_p = cos_x <= cos_b ? cos_x * cos_b + sin_x * sin_b : 1.0;
  double imp = f[10] * cos_p / clamp_min(std::max(dist2, f[12]), 1e-100);
  if (!(cos_p > f[9])) imp = 0.0;
  const double cos_i = std::min(std::fabs(sum3(w0 * n[0], w1 * n[1], w2 * n[2])), 1.0);
  const double sin_i = std::sqrt(clamp_min(1 - cos_i * cos_i, 0.0));
  const double cos_pi = cos_i <= cos_b ? cos_i * cos_b + sin_i * sin_b : 1.0;
  if (n[0] != 0 || n[1] != 0 || n[2] != 0) imp = imp * cos_pi;
  return clamp_min(imp, 0.0);
}

inline double node_importance(const TrtLightTree& t, int64_t node, const double* p, const double* n) {
  return importance(t.feat + node * kFeat, p, n);
}

// tree.py _descend: one stochastic descent from `node` with a remapped uniform.
void descend(const TrtLightTree& t, int64_t node, const double* p, const double* n, double u, int64_t* leaf,
             double* prob) {
  double q_all = 1.0;
  while (t.child[node] >= 0) {
    const int64_t c0 = t.child[node];
    const double i0 = node_importance(t, c0, p, n), i1 = node_importance(t, c0 + 1, p, n);
    const double total = i0 + i1;
    if (!(total > 0)) {
      *leaf = -1;
      *prob = 0.0;
      return;
    }
    const double tc = clamp_min(total, 1e-300);
    const double p0 = i0 / tc;
    const bool go1 = (u >= p0 && i1 > 0) || !(i0 > 0);
    const double q = (go1 ? i1 : i0) / tc;
    const double u_next = go1 ? (u - p0) / clamp_min(1 - p0, 1e-300) : u / clamp_min(p0, 1e-300);
    node = c0 + (go1 ? 1 : 0);
    q_all = q_all * q;
    u = std::min(std::max(u_next, 0.0), kOneMinusEps);
  }
  *leaf = node;
  *prob = q_all;
}

// split.py split_error: the paper's splitting error of `node` at p, in [0, 1].
double split_error(const TrtLightTree& t, int64_t node, const double* p) {
  const double* f = t.feat + node * kFeat;
  const double e0 = p[0] - f[0], e1 = p[1] - f[1], e2 = p[2] - f[2];
  const double d = std::sqrt(sum3(e0 * e0, e1 * e1, e2 * e2)) / t.scale;
  const double r = f[3] / t.scale;
  double a = d - r, b = d + r;
  const bool inside = a <= 0;
  a = clamp_min(a, 1e-150);
  b = clamp_min(b, 1e-150);
  const double e_g = 1 / (a * b);
  const double v_g = (b - a) * (b - a) / (3 * (a * a * a) * (b * b * b));
  const double e_e = t.power_mean[node] / t.power_scale;
  const double v_e = t.power_var[node] / (t.power_scale * t.power_scale);
  const double sigma = std::sqrt(clamp_min(v_e * v_g + v_e * (e_g * e_g) + (e_e * e_e) * v_g, 0.0));
  const double err = 1 - std::pow(1 + sigma, -0.25);
  return (inside || !std::isfinite(err)) ? 1.0 : err;
}

// split.py split_cut for one lane: rounds in which the open nodes whose error exceeds the
// threshold are replaced by their children, granted by decreasing error (ties by slot) while slots
// are free; the r-th granted request puts its second child in the r-th empty slot; children
// without importance are dropped. `slots` (m) receives the cut, -1 for unused slots.
void split_cut(const TrtLightTree& t, const double* p, const double* n, double threshold, int m, int64_t* slots,
               CutScratch& w) {
  std::vector<double>& err = w.err;
  std::vector<int>&order = w.order, &empties = w.empties;
  std::vector<uint8_t>& open = w.open;
  for (int j = 0; j < m; ++j) slots[j] = -1;
  if (t.num_nodes == 0) return;
  slots[0] = (t.num_nodes == 1 && !(node_importance(t, 0, p, n) > 0)) ? -1 : 0;
  for (int j = 0; j < m; ++j) open[j] = slots[j] >= 0 && t.child[slots[j]] >= 0;
  for (;;) {
    bool any_open = false;
    for (int j = 0; j < m; ++j) any_open = any_open || open[j];
    if (!any_open) return;
    int free_slots = 0;
    empties.clear();
    for (int j = 0; j < m; ++j) {
      err[j] = open[j] ? split_error(t, slots[j], p) : -1.0;
      if (slots[j] < 0) {
        ++free_slots;
        empties.push_back(j);
      }
      order[j] = j;
    }
    std::stable_sort(order.begin(), order.begin() + m, [&](int a, int b) { return err[a] > err[b]; });
    // the wanted requests (error above the threshold) come first in `order`; the first free_slots are granted
    int granted = 0;
    for (int r = 0; r < std::min(free_slots, m); ++r) {
      const int j = order[r];
      if (!(open[j] && err[j] > threshold)) break;
      ++granted;
    }
    if (granted == 0) return;
    for (int j = 0; j < m; ++j) open[j] = 0;  // reused as "changed this round"
    for (int r = 0; r < granted; ++r) {
      const int j = order[r];
      const int64_t c0 = t.child[slots[j]];
      slots[j] = c0;
      slots[empties[r]] = c0 + 1;
      open[j] = open[empties[r]] = 1;
    }
    for (int j = 0; j < m; ++j) {
      if (!open[j]) continue;
      if (!(node_importance(t, slots[j], p, n) > 0)) slots[j] = -1;
      open[j] = slots[j] >= 0 && t.child[slots[j]] >= 0;
    }
  }
}

// tree.py pmf (from a leaf to the root) or split.py split_pmf (up to the cut's node when `cut`).
double walk_up(const TrtLightTree& t, int64_t node, const double* p, const double* n, const int64_t* cut, int m) {
  double prob = 1.0;
  for (;;) {
    if (cut != nullptr) {
      for (int j = 0; j < m; ++j)
        if (cut[j] == node) return prob;
    }
    const int64_t par = t.parent[node];
    if (par < 0) return cut != nullptr ? 0.0 : prob;
    const int64_t c0 = t.child[par];
    const double i0 = node_importance(t, c0, p, n), i1 = node_importance(t, c0 + 1, p, n);
    const double total = i0 + i1;
    const double mine = node == c0 ? i0 : i1;
    prob = prob * (total > 0 ? mine / clamp_min(total, 1e-300) : 0.0);
    node = par;
  }
}

}  // namespace lbvh
}  // namespace trt

namespace {

using trt::lbvh::CutScratch;
using trt::lbvh::descend;
using trt::lbvh::kOneMinusEps;
using trt::lbvh::split_cut;
using trt::lbvh::walk_up;

constexpr int64_t kChunk = 256;

void lanes(int64_t count, int threads, const std::function<void(int64_t, int64_t)>& fn) {
  const int64_t chunks = (count + kChunk - 1) / kChunk;
  trt::parallel_for(chunks, count >= 2 * kChunk ? threads : 1, [&](int64_t c) {
    fn(c * kChunk, std::min(count, (c + 1) * kChunk));
  });
}

}  // namespace

// One descent per lane from start[i] (the root where start is null): leaf node and its probability.
TRT_API int trt_lbvh_descend(const TrtLightTree* tree, int64_t count, const int64_t* start, const double* p,
                              const double* n, const double* u, int64_t* out_leaf, double* out_prob, int threads) {
  TRT_GUARD({
    const TrtLightTree& t = *tree;
    lanes(count, threads, [&](int64_t a, int64_t b) {
      for (int64_t i = a; i < b; ++i) descend(t, start ? start[i] : 0, p + 3 * i, n + 3 * i, u[i], out_leaf + i,
                                              out_prob + i);
    });
  })
}

// The probability of reaching leaf node[i] from the root (LightBVH.pmf without the infinite lights).
TRT_API int trt_lbvh_pmf(const TrtLightTree* tree, int64_t count, const int64_t* node, const double* p,
                          const double* n, double* out_prob, int threads) {
  TRT_GUARD({
    const TrtLightTree& t = *tree;
    lanes(count, threads, [&](int64_t a, int64_t b) {
      for (int64_t i = a; i < b; ++i) out_prob[i] = walk_up(t, node[i], p + 3 * i, n + 3 * i, nullptr, 0);
    });
  })
}

// The split cut (count, m) at every lane (split.py split_cut).
TRT_API int trt_lbvh_split_cut(const TrtLightTree* tree, int64_t count, const double* p, const double* n,
                                double threshold, int m, int64_t* out_slots, int threads) {
  TRT_GUARD({
    trt::require(m >= 1 && m <= 64, "trt_lbvh_split_cut: m must be in 1..64");
    const TrtLightTree& t = *tree;
    lanes(count, threads, [&](int64_t a, int64_t b) {
      CutScratch w(m);
      for (int64_t i = a; i < b; ++i) split_cut(t, p + 3 * i, n + 3 * i, threshold, m, out_slots + i * m, w);
    });
  })
}

// Splitting's samples: the cut (count, m), then one descent below every slot with u[i * u_stride +
// u_offset + j]; out_leaf -1 and out_prob 0 in unused slots and failed descents.
TRT_API int trt_lbvh_sample_split(const TrtLightTree* tree, int64_t count, const double* p, const double* n,
                                   const double* u, int64_t u_stride, int64_t u_offset, double threshold, int m,
                                   int64_t* out_leaf, double* out_prob, int threads) {
  TRT_GUARD({
    trt::require(m >= 1 && m <= 64, "trt_lbvh_sample_split: m must be in 1..64");
    const TrtLightTree& t = *tree;
    lanes(count, threads, [&](int64_t a, int64_t b) {
      CutScratch w(m);
      std::vector<int64_t>& cut = w.cut;
      for (int64_t i = a; i < b; ++i) {
        split_cut(t, p + 3 * i, n + 3 * i, threshold, m, cut.data(), w);
        for (int j = 0; j < m; ++j) {
          int64_t* leaf = out_leaf + i * m + j;
          double* prob = out_prob + i * m + j;
          if (cut[j] < 0) {
            *leaf = -1;
            *prob = 0.0;
            continue;
          }
          const double uj = std::min(std::max(u[i * u_stride + u_offset + j], 0.0), kOneMinusEps);
          descend(t, cut[j], p + 3 * i, n + 3 * i, uj, leaf, prob);
        }
      }
    });
  })
}

// The probability of leaf node[i] within its slot of the cut at lane i (split.py split_pmf, tree part).
TRT_API int trt_lbvh_split_pmf(const TrtLightTree* tree, int64_t count, const int64_t* node, const double* p,
                                const double* n, double threshold, int m, double* out_prob, int threads) {
  TRT_GUARD({
    trt::require(m >= 1 && m <= 64, "trt_lbvh_split_pmf: m must be in 1..64");
    const TrtLightTree& t = *tree;
    lanes(count, threads, [&](int64_t a, int64_t b) {
      CutScratch w(m);
      std::vector<int64_t>& cut = w.cut;
      for (int64_t i = a; i < b; ++i) {
        split_cut(t, p + 3 * i, n + 3 * i, threshold, m, cut.data(), w);
        out_prob[i] = walk_up(t, node[i], p + 3 * i, n + 3 * i, cut.data(), m);
      }
    });
  })
}
