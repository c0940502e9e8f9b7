// The light BVH's queries for one shading point (light_bvh.cpp), for the C ABI there and for the
// path tracer's next-event estimation (torchrt/integrators/csrc).
#pragma once

#include <cstdint>
#include <vector>

extern "C" {
// The tree, as torchrt/lights/light_bvh/native.py's ctypes Structure lays it out.
struct TrtLightTree {
  const double* feat;        // (M,13)
  const int64_t* child;      // (M,)
  const int64_t* parent;     // (M,)
  const double* power_mean;  // (M,)
  const double* power_var;   // (M,)
  int64_t num_nodes;
  double scale;        // diameter of the root's bounding sphere
  double power_scale;  // mean power of the tree's lights
};
}

namespace trt {
namespace lbvh {

constexpr int kFeat = 13;
constexpr double kOneMinusEps = 1.0 - 1.1102230246251565e-16;  // 1 - 2^-53

// Per-thread work space of split_cut for cuts of m slots (and the cut itself, for the callers that
// only walk or descend from it).
struct CutScratch {
  explicit CutScratch(int m) : err(m), order(m), open(m), cut(m) { empties.reserve(m); }
  std::vector<double> err;
  std::vector<int> order, empties;
  std::vector<uint8_t> open;
  std::vector<int64_t> cut;
};

// pbrt-v4's LightBounds::Importance of node feature row f at (p, n); n = 0: no normal.
double importance(const double* f, const double* p, const double* n);
// One stochastic descent from `node` with uniform u: the leaf (-1 when none has importance) and its probability.
void descend(const TrtLightTree& t, int64_t node, const double* p, const double* n, double u, int64_t* leaf,
             double* prob);
// The paper's splitting error of `node` at p, in [0, 1].
double split_error(const TrtLightTree& t, int64_t node, const double* p);
// The adaptive split cut at (p, n): m slots, -1 where unused.
void split_cut(const TrtLightTree& t, const double* p, const double* n, double threshold, int m, int64_t* slots,
               CutScratch& w);
// The probability of leaf `node` from the root (cut null), or within its slot of `cut` (m slots).
double walk_up(const TrtLightTree& t, int64_t node, const double* p, const double* n, const int64_t* cut, int m);

}  // namespace lbvh
}  // namespace trt
