// The light set of torchrt.lights for one shading point: light selection (uniform, power, light BVH,
// with adaptive splitting), sampling every light kind, and scoring a BSDF-sampled hit or an escaping
// ray for multiple importance sampling.
//
// Each function follows the tensor code it names (torchrt/lights/{lightset,sampling,envmap,
// selection}.py, torchrt/sampling/{warps,discrete,distribution2d}.py, the light BVH of
// torchrt/lights/light_bvh) in the same precision; tests/lights/test_native_lights.py holds the two
// together lane by lane. pdfs are per unit solid angle at the shading point and include the selection
// probability unless a name says otherwise; selection pmfs are probabilities.
#pragma once

#include <cmath>
#include <cstdint>

#include "light_bvh.h"
#include "trt_math.h"

extern "C" {
// An environment: a constant radiance, or a latitude-longitude map with its sampling distribution
// (torchrt/lights/native.py packs EnvironmentMap and ConstantEnvironment into it).
struct TrtEnvironment {
  int32_t is_map;
  int32_t height, width;        // the image's rows and columns
  int32_t has_rotation;
  float radiance[3];            // constant
  float scale;
  float rotation[9];            // row-major: local = d @ rotation, world = local @ rotation^T
  const float* texels;          // (H, W + 1, 3): the first column repeated at the end
  const double* marginal_cdf;   // (H,) over the H - 1 rows of cells
  const double* conditional;    // (H - 1, W + 1) conditional CDFs, each row offset by its index
  const double* cond_cdf;       // (H - 1, W + 1) the same without the offsets
  const double* func;           // (H - 1, W) cell masses
  double integral;              // the distribution's integral (the mean of func)
  const double* cos_rows;       // (H,) cos theta at the rows of texel centres
  const double* dcos;           // (H - 1,) the cos theta extent of each row of cells
};

struct TrtLights {
  int64_t count;                // K lights: triangles, spheres, points, environments, directional
  const int64_t* kind;          // (K,) trt::lights::Kind
  const int64_t* local;         // (K,) index within the kind
  int64_t offsets[5];           // first light of each kind
  const int64_t* light_of_prim; // (P,) light of each scene primitive, -1
  int64_t num_prims;
  const float* tri;             // (T, 9)
  const float* tri_radiance;    // (T, 3)
  const float* tri_area;        // (T,)
  const float* sph_center;      // (S, 3)
  const float* sph_radius;      // (S,)
  const float* sph_radiance;    // (S, 3)
  const float* pt_position;     // (Q, 3)
  const float* pt_intensity;
  const float* pt_axis;
  const float* pt_cutoff;       // (Q,) radians
  const float* pt_beam;
  const float* dir_direction;   // (D, 3)
  const float* dir_irradiance;
  const TrtEnvironment* environments;
  int64_t num_environments;
  int32_t sphere_cone;          // 1: sample spheres by their cone, 0: by area
  int32_t selector;             // 0 uniform, 1 power (alias table), 2 light BVH
  const double* alias_prob;     // (K,)
  const int64_t* alias_index;
  const double* pmf_table;      // (K,)
  TrtLightTree tree;            // the light BVH (selector 2)
  const int64_t* leaf_light;    // (M,) light at each leaf, -1 inside
  const int64_t* leaf_of_light; // (K,) leaf of each light, -1
  const int64_t* infinite;      // (n_inf,) infinite lights with power
  int64_t num_infinite;
  int32_t split_lights;         // > 1: adaptive splitting
  double split_threshold;
};
}

namespace trt {
namespace lights {

enum Kind { kTriangle = 0, kSphere = 1, kPoint = 2, kInfinite = 3, kDirectional = 4 };

constexpr float kPi = 3.14159265358979323846f;
constexpr double kPiD = 3.14159265358979323846;
constexpr double kOneMinusEps = 1.0 - 1.1102230246251565e-16;  // 1 - 2^-53

// What LightSet.sample_li gives for one sample.
struct Sample {
  V3 wi{0.0f, 0.0f, 0.0f};
  V3 radiance{0.0f, 0.0f, 0.0f};
  float pdf = 0.0f;
  bool delta = false;
  V3 point{0.0f, 0.0f, 0.0f};
  V3 normal{0.0f, 0.0f, 0.0f};
  bool finite = true;
  bool valid = false;
};

// ------------------------------------------------------------------------------------------ frames
// geometry/frame.py orthonormal_basis (Duff et al. 2017)
inline void basis(V3 n, V3& s, V3& t) {
  const float sign = n.z >= 0.0f ? 1.0f : -1.0f;
  const float a = -1.0f / (sign + n.z);
  const float b = n.x * n.y * a;
  s = V3{1.0f + sign * n.x * n.x * a, sign * b, -sign * n.x};
  t = V3{b, sign + n.y * n.y * a, -n.y};
}
inline V3 local_to_world(V3 v, V3 n) {
  V3 s, t;
  basis(n, s, t);
  return (v.x * s + v.y * t) + v.z * n;
}

// geometry/spheres.py intersect_spheres with t in (0, inf): whether hit, and t (inf otherwise)
inline bool intersect_sphere(V3 o, V3 d, V3 c, float radius, float& t_out) {
  const V3 f = o - c;
  const float a = dot(d, d);
  const float beta = dot(f, d);
  const float safe_a = a > 0.0f ? a : 1.0f;
  const V3 closest = f - d * (beta / safe_a);
  const float r2 = radius * radius;
  const float disc = safe_a * (r2 - dot(closest, closest));
  const float cc = dot(f, f) - r2;
  const float root = std::sqrt(clamp_min(disc, 0.0f));
  const float q = -(beta + std::copysign(root, beta));
  const float safe_q = q == 0.0f ? 1.0f : q;
  const float ta = q == 0.0f ? 0.0f : cc / safe_q;
  const float tb = q / safe_a;
  const float t0 = std::fmin(ta, tb), t1 = std::fmax(ta, tb);
  const bool ok = disc >= 0.0f && a > 0.0f;
  const bool use0 = ok && t0 > 0.0f && t0 < INFINITY;
  const bool use1 = ok && !use0 && t1 > 0.0f && t1 < INFINITY;
  t_out = use0 ? t0 : (use1 ? t1 : INFINITY);
  return use0 || use1;
}

// ------------------------------------------------------------------------------------------ shapes
struct ShapeSample {
  V3 wi, point, normal;
  float pdf;
  bool valid;
};

// lights/sampling.py _to_solid_angle
inline void to_solid_angle(V3 p, V3 x, V3 n, float pdf_area, V3& wi, float& cos_l, float& pdf) {
  const V3 d = x - p;
  const float dist2 = dot(d, d);
  const float dist = std::sqrt(dist2);
  wi = d / clamp_min(dist, 1e-30f);
  cos_l = dot(n, -wi);
  pdf = pdf_area * dist2 / clamp_min(std::fabs(cos_l), 1e-30f);
}

// lights/sampling.py triangle_area_sample (warps.py square_to_uniform_triangle: Heitz 2019)
inline ShapeSample triangle_sample(V3 p, const float* v, float u0, float u1) {
  const bool lower = u0 < u1;
  const float b0 = lower ? u0 / 2.0f : u0 - u1 / 2.0f;
  const float b1 = lower ? u1 - u0 / 2.0f : u1 / 2.0f;
  const float c1 = b1, c2 = 1.0f - b0 - b1;
  const V3 v0 = load3(v), v1 = load3(v + 3), v2 = load3(v + 6);
  const V3 x = ((1.0f - c1 - c2) * v0 + c1 * v1) + c2 * v2;
  const V3 cr = cross(v1 - v0, v2 - v0);
  const float area = 0.5f * length(cr);
  const V3 n = cr / clamp_min(2.0f * area, 1e-30f);
  ShapeSample s;
  float cos_l;
  to_solid_angle(p, x, n, 1.0f / clamp_min(area, 1e-30f), s.wi, cos_l, s.pdf);
  s.valid = area > 0.0f && std::fabs(cos_l) > 0.0f;
  s.pdf = s.valid ? s.pdf : 0.0f;
  s.point = x;
  s.normal = n;
  return s;
}

// warps.py square_to_uniform_sphere
inline V3 uniform_sphere(float u0, float u1) {
  const float z = 1.0f - 2.0f * u0;
  const float r = std::sqrt(clamp_min(1.0f - z * z, 0.0f));
  double s, c;
  sincos_d(6.28318530717958647692f * u1, s, c);
  return V3{r * static_cast<float>(c), r * static_cast<float>(s), z};
}

// lights/sampling.py sphere_area_sample
inline ShapeSample sphere_area_sample(V3 p, V3 c, float r, float u0, float u1) {
  const V3 n = uniform_sphere(u0, u1);
  const V3 x = c + n * r;
  ShapeSample s;
  float cos_l;
  to_solid_angle(p, x, n, 1.0f / (12.5663706143591729539f * (r * r)), s.wi, cos_l, s.pdf);
  const V3 pc = p - c;
  const bool inside = dot(pc, pc) < r * r;
  s.valid = cos_l > 0.0f || (inside && cos_l < 0.0f);
  s.pdf = s.valid ? s.pdf : 0.0f;
  s.point = x;
  s.normal = n;
  return s;
}

// lights/sampling.py _cos_max
inline void cone_of(V3 p, V3 c, float r, float& cos_max, float& one_minus) {
  const V3 cp = c - p;
  const float d2 = dot(cp, cp);
  const float sin2 = clamp_max(r * r / clamp_min(d2, 1e-30f), 1.0f);
  one_minus = sin2 / (1.0f + std::sqrt(clamp_min(1.0f - sin2, 0.0f)));
  cos_max = 1.0f - one_minus;
}

// lights/sampling.py sphere_cone_sample (lesson L3), area sampling from inside the sphere
inline ShapeSample sphere_cone_sample(V3 p, V3 c, float r, float u0, float u1) {
  float cos_max, one_minus;
  cone_of(p, c, r, cos_max, one_minus);
  const V3 axis = normalize(c - p);
  const float cos_t = (1.0f - u0) + u0 * cos_max;
  const float sin_t = std::sqrt(clamp_min(1.0f - cos_t * cos_t, 0.0f));
  double sp, cp;
  sincos_d(6.28318530717958647692f * u1, sp, cp);
  const V3 local{sin_t * static_cast<float>(cp), sin_t * static_cast<float>(sp), cos_t};
  const V3 wi = local_to_world(local, axis);
  float t;
  const bool hit = intersect_sphere(p, wi, c, r, t);
  const V3 cpv = c - p;
  const float t_tangent = std::sqrt(clamp_min(dot(cpv, cpv) - r * r, 0.0f));
  t = hit ? t : t_tangent;
  const V3 x = p + wi * t;
  const V3 n = normalize(x - c);
  const float pdf = 1.0f / (6.28318530717958647692f * clamp_min(one_minus, 1e-30f));
  const bool inside = dot(cpv, cpv) <= r * r;
  if (inside) return sphere_area_sample(p, c, r, u0, u1);
  return ShapeSample{wi, x, n, pdf, true};
}

// lights/sampling.py sphere_cone_pdf
inline float sphere_cone_pdf(V3 p, V3 c, float r, V3 wi) {
  float cos_max, one_minus;
  cone_of(p, c, r, cos_max, one_minus);
  const V3 axis = normalize(c - p);
  const float pdf = 1.0f / (6.28318530717958647692f * clamp_min(one_minus, 1e-30f));
  return dot(wi, axis) >= cos_max ? pdf : 0.0f;
}

// lights/sampling.py sphere_cone_pdf_of_hit: the density along a direction known to hit the sphere
inline float sphere_cone_pdf_of_hit(V3 p, V3 c, float r, float dist2, float cos_l) {
  float cos_max, one_minus;
  cone_of(p, c, r, cos_max, one_minus);
  const float cone = 1.0f / (6.28318530717958647692f * clamp_min(one_minus, 1e-30f));
  const V3 cp = c - p;
  const float area = dist2 / (clamp_min(cos_l, 1e-30f) * 4.0f * kPi * (r * r));
  return dot(cp, cp) <= r * r ? area : cone;
}

// lightset.py spot_falloff (Mitsuba 3's spot profile; points pass cutoff = beam = pi)
inline float spot_falloff(float cos_theta, float cutoff, float beam) {
  const float angle = acos_f(clamp(cos_theta, -1.0f, 1.0f));
  const float ramp = (cutoff - angle) / clamp_min(cutoff - beam, 1e-12f);
  const float inside = cos_theta >= cos_f(beam) ? 1.0f : clamp(ramp, 0.0f, 1.0f);
  return (cos_theta > cos_f(cutoff) || cutoff >= kPi) ? inside : 0.0f;
}

// ------------------------------------------------------------------------------------------ environments
// distribution2d.py _invert_rows for one lane: the cell of `row` whose CDF interval holds u
inline void invert_row(const double* flat, const double* cdf, int64_t row, int64_t n, double u_in, int64_t& idx,
                       double& frac) {
  const double u = clamp(u_in, 0.0, 1.0 - 2.3283064365386963e-10);  // 1 - 2^-32
  const double target = u + static_cast<double>(row);
  const double* seg = flat + row * (n + 1);
  int64_t lo = 0, hi = n + 1;  // the last k with seg[k] <= target (searchsorted right, minus one)
  while (lo < hi) {
    const int64_t mid = (lo + hi) / 2;
    if (seg[mid] <= target) {
      lo = mid + 1;
    } else {
      hi = mid;
    }
  }
  int64_t pos = lo - 1;
  pos = pos < 0 ? 0 : (pos > n - 1 ? n - 1 : pos);
  idx = pos;
  const double* c = cdf + row * (n + 1);
  const double low = c[pos], width = c[pos + 1] - low;
  const double f = width > 0.0 ? (u - low) / clamp_min(width, 1e-300) : 0.0;
  frac = clamp(f, 0.0, 1.0 - 2.3283064365386963e-10);
}

inline V3 env_to_local(const TrtEnvironment& e, V3 d) {
  const V3 n = normalize(d);
  if (!e.has_rotation) return n;
  const float* r = e.rotation;
  // d @ R: component j = sum_i d_i R_ij
  float x = 0.0f, y = 0.0f, z = 0.0f;
  x += n.x * r[0], x += n.y * r[3], x += n.z * r[6];
  y += n.x * r[1], y += n.y * r[4], y += n.z * r[7];
  z += n.x * r[2], z += n.y * r[5], z += n.z * r[8];
  return V3{x, y, z};
}
inline V3 env_to_world(const TrtEnvironment& e, V3 v) {
  if (!e.has_rotation) return v;
  const float* r = e.rotation;
  // v @ R^T: component j = sum_i v_i R_ji
  float x = 0.0f, y = 0.0f, z = 0.0f;
  x += v.x * r[0], x += v.y * r[1], x += v.z * r[2];
  y += v.x * r[3], y += v.y * r[4], y += v.z * r[5];
  z += v.x * r[6], z += v.y * r[7], z += v.z * r[8];
  return V3{x, y, z};
}

// envmap.py EnvironmentMap._lookup: bilinear radiance and the cell's density along world direction d
inline void env_lookup(const TrtEnvironment& e, V3 d, V3* radiance, float* pdf) {
  const int64_t h = e.height, w = e.width;
  const V3 v = env_to_local(e, d);
  const float uu = atan2_f(v.x, -v.z) * static_cast<float>(1.0 / (2.0 * kPiD));
  const float vv = acos_f(clamp(v.y, -1.0f, 1.0f)) * static_cast<float>(1.0 / kPiD);
  const float u = uu - static_cast<float>(0.5 / static_cast<double>(w));
  const float x = (u - std::floor(u)) * static_cast<float>(w);
  const float y = vv * static_cast<float>(h - 1);
  int64_t px = x > 0.0f ? static_cast<int64_t>(x) : 0;
  px = px > w - 1 ? w - 1 : px;
  int64_t py = y > 0.0f ? static_cast<int64_t>(y) : 0;
  py = py > h - 2 ? h - 2 : py;
  if (radiance != nullptr) {
    const float fx = x - static_cast<float>(px), fy = y - static_cast<float>(py);
    const int64_t i = py * (w + 1) + px;
    const float* t = e.texels;
    const V3 t00 = load3(t + 3 * i), t01 = load3(t + 3 * (i + 1));
    const V3 t10 = load3(t + 3 * (i + w + 1)), t11 = load3(t + 3 * (i + w + 2));
    const V3 top = (1.0f - fx) * t00 + fx * t01;
    const V3 bottom = (1.0f - fx) * t10 + fx * t11;
    *radiance = ((1.0f - fy) * top + fy * bottom) * e.scale;
  }
  if (pdf != nullptr) {
    const double cell = e.integral <= 0.0 ? 1.0 : e.func[py * w + px] / e.integral;
    const double p_cell = cell / static_cast<double>(w * (h - 1));
    *pdf = static_cast<float>(p_cell / ((2.0 * kPiD / static_cast<double>(w)) * e.dcos[py]));
  }
}

inline void env_eval_pdf(const TrtEnvironment& e, V3 d, V3& radiance, float& pdf) {
  if (!e.is_map) {
    radiance = load3(e.radiance);
    pdf = static_cast<float>(1.0 / (4.0 * kPiD));
    return;
  }
  env_lookup(e, d, &radiance, &pdf);
}

// envmap.py EnvironmentMap.sample / ConstantEnvironment.sample: (wi, radiance, pdf)
inline void env_sample(const TrtEnvironment& e, float u0, float u1, V3& wi, V3& radiance, float& pdf) {
  if (!e.is_map) {
    wi = uniform_sphere(u0, u1);
    radiance = load3(e.radiance);
    pdf = static_cast<float>(1.0 / (4.0 * kPiD));
    return;
  }
  const int64_t w = e.width, rows = e.height - 1;
  int64_t row, col;
  double fv, fu;
  invert_row(e.marginal_cdf, e.marginal_cdf, 0, rows, u1, row, fv);
  invert_row(e.conditional, e.cond_cdf, row, w, u0, col, fu);
  const double phi = (static_cast<double>(col) + fu + 0.5) * (2.0 * kPiD / static_cast<double>(w));
  const double cos_t = clamp(e.cos_rows[row] - fv * e.dcos[row], -1.0, 1.0);
  const double sin_t = std::sqrt(clamp_min(1.0 - cos_t * cos_t, 0.0));
  double sp, cp;
  sincos_d(phi, sp, cp);
  const V3 local{static_cast<float>(sp * sin_t), static_cast<float>(cos_t), static_cast<float>(-cp * sin_t)};
  wi = env_to_world(e, local);
  env_lookup(e, wi, &radiance, &pdf);
  radiance = pdf > 0.0f ? radiance : V3{0.0f, 0.0f, 0.0f};
}

// ------------------------------------------------------------------------------------------ selection
inline void as_double(V3 a, double out[3]) {
  out[0] = a.x, out[1] = a.y, out[2] = a.z;
}

inline double p_infinite(const TrtLights& L) {
  if (L.num_infinite == 0) return 0.0;
  return static_cast<double>(L.num_infinite) / static_cast<double>(L.num_infinite + (L.tree.num_nodes ? 1 : 0));
}

// light_bvh/tree.py LightBVH.sample: (light, pmf), -1 and 0 where no light has importance
inline void bvh_sample(const TrtLights& L, const double* p, const double* n, double u, int64_t& light, double& pmf) {
  light = -1;
  pmf = 0.0;
  const double p_inf = p_infinite(L);
  const int64_t n_inf = L.num_infinite;
  if (n_inf && u < p_inf) {
    int64_t idx = static_cast<int64_t>(u / p_inf * static_cast<double>(n_inf));
    idx = idx > n_inf - 1 ? n_inf - 1 : idx;
    light = L.infinite[idx];
    pmf = p_inf / static_cast<double>(n_inf);
    return;
  }
  if (L.tree.num_nodes == 0) return;
  const double uf = clamp((u - p_inf) / (1.0 - p_inf), 0.0, kOneMinusEps);
  int64_t leaf;
  double prob;
  lbvh::descend(L.tree, 0, p, n, uf, &leaf, &prob);
  if (L.tree.num_nodes == 1 && !(lbvh::importance(L.tree.feat, p, n) > 0.0)) leaf = -1, prob = 0.0;
  light = leaf >= 0 ? L.leaf_light[leaf] : -1;
  pmf = prob * (1.0 - p_inf);
}

inline bool is_infinite_light(const TrtLights& L, int64_t light) {
  for (int64_t j = 0; j < L.num_infinite; ++j)
    if (L.infinite[j] == light) return true;
  return false;
}

// light_bvh/tree.py LightBVH.pmf
inline double bvh_pmf(const TrtLights& L, const double* p, const double* n, int64_t light) {
  const bool valid = light >= 0 && light < L.count;
  if (!valid) return 0.0;
  const double p_inf = p_infinite(L);
  double out = 0.0;
  if (L.num_infinite && is_infinite_light(L, light)) out = p_inf / static_cast<double>(L.num_infinite);
  if (L.tree.num_nodes == 0) return out;
  const int64_t node = L.leaf_of_light[light];
  if (node < 0) return out;
  double prob = 1.0;
  if (L.tree.num_nodes == 1 && !(lbvh::importance(L.tree.feat, p, n) > 0.0)) prob = 0.0;
  if (node > 0) prob = prob * lbvh::walk_up(L.tree, node, p, n, nullptr, 0);
  return prob * (1.0 - p_inf);
}

// split.py split_pmf: the probability of `light` within its slot of the split cut at (p, n)
inline double split_pmf(const TrtLights& L, const double* p, const double* n, int64_t light,
                        lbvh::CutScratch& scratch) {
  const int64_t n_inf = L.num_infinite;
  if (L.split_lights <= 1 || (n_inf && L.tree.num_nodes == 0)) return bvh_pmf(L, p, n, light);
  if (!(light >= 0 && light < L.count)) return 0.0;
  if (n_inf && is_infinite_light(L, light)) return 1.0 / static_cast<double>(n_inf);
  if (L.tree.num_nodes == 0) return 0.0;
  const int64_t node = L.leaf_of_light[light];
  if (node < 0) return 0.0;
  const int m = L.split_lights - (n_inf ? 1 : 0);
  lbvh::split_cut(L.tree, p, n, L.split_threshold, m, scratch.cut.data(), scratch);
  return lbvh::walk_up(L.tree, node, p, n, scratch.cut.data(), m);
}

// lightset.py LightSet.selection_pmf (p, n: the shading point and its normal, float)
inline float selection_pmf(const TrtLights& L, V3 p, V3 n, int64_t light, lbvh::CutScratch& scratch) {
  if (L.count == 0 || light < 0) return 0.0f;
  if (L.selector == 0) return static_cast<float>(1.0 / static_cast<double>(L.count));
  if (L.selector == 1) return static_cast<float>(L.pmf_table[light]);
  double pd[3], nd[3];
  as_double(p, pd);
  as_double(n, nd);
  if (L.split_lights > 1) return static_cast<float>(split_pmf(L, pd, nd, light, scratch));
  return static_cast<float>(bvh_pmf(L, pd, nd, light));
}

// selection.py: the sampler's sample(u, p, n) -> (light, pmf)
inline void select(const TrtLights& L, V3 p, V3 n, float u, int64_t& light, float& pmf) {
  const int64_t k = L.count;
  if (L.selector == 0) {
    int64_t i = static_cast<int64_t>(static_cast<double>(u) * static_cast<double>(k));
    light = i > k - 1 ? k - 1 : i;
    pmf = static_cast<float>(1.0 / static_cast<double>(k));
    return;
  }
  if (L.selector == 1) {
    const double scaled = static_cast<double>(u) * static_cast<double>(k);
    int64_t i = static_cast<int64_t>(scaled);
    i = i > k - 1 ? k - 1 : i;
    const bool keep = (scaled - static_cast<double>(i)) < L.alias_prob[i];
    light = keep ? i : L.alias_index[i];
    pmf = static_cast<float>(L.pmf_table[light]);
    return;
  }
  double pd[3], nd[3], pm;
  as_double(p, pd);
  as_double(n, nd);
  bvh_sample(L, pd, nd, static_cast<double>(u), light, pm);
  pmf = static_cast<float>(pm);
}

// ------------------------------------------------------------------------------------------ sampling
// lightset.py LightSet._sample_kind and _sample_chosen for one lane: a point on `light` (chosen with
// probability pmf) seen from p
inline Sample sample_chosen(const TrtLights& L, V3 p, int64_t light, float pmf, float u0, float u1) {
  Sample s;
  if (light < 0 || L.count == 0) return s;
  const int64_t kind = L.kind[light], i = L.local[light];
  float pdf = 0.0f;
  bool valid = false;
  switch (kind) {
    case kTriangle: {
      const ShapeSample t = triangle_sample(p, L.tri + 9 * i, u0, u1);
      const bool front = dot(t.normal, -t.wi) > 0.0f;
      s.wi = t.wi, s.point = t.point, s.normal = t.normal, s.radiance = load3(L.tri_radiance + 3 * i);
      pdf = t.pdf, valid = t.valid && front;
      break;
    }
    case kSphere: {
      const V3 c = load3(L.sph_center + 3 * i);
      const float r = L.sph_radius[i];
      const ShapeSample t = L.sphere_cone ? sphere_cone_sample(p, c, r, u0, u1) : sphere_area_sample(p, c, r, u0, u1);
      const bool front = dot(t.normal, -t.wi) > 0.0f;
      s.wi = t.wi, s.point = t.point, s.normal = t.normal, s.radiance = load3(L.sph_radiance + 3 * i);
      pdf = t.pdf, valid = t.valid && front;
      break;
    }
    case kPoint: {
      const V3 pos = load3(L.pt_position + 3 * i);
      const V3 d = pos - p;
      const float dist2 = dot(d, d);
      s.wi = d / std::sqrt(clamp_min(dist2, 1e-30f));
      const float falloff = spot_falloff(-dot(s.wi, load3(L.pt_axis + 3 * i)), L.pt_cutoff[i], L.pt_beam[i]);
      s.radiance = load3(L.pt_intensity + 3 * i) * (falloff / clamp_min(dist2, 1e-30f));
      s.point = pos;
      s.delta = true;
      pdf = 1.0f, valid = dist2 > 0.0f && falloff > 0.0f;
      break;
    }
    case kDirectional: {
      s.wi = -load3(L.dir_direction + 3 * i);
      s.radiance = load3(L.dir_irradiance + 3 * i);
      s.delta = true;
      s.finite = false;
      pdf = 1.0f, valid = true;
      break;
    }
    default: {
      env_sample(L.environments[i], u0, u1, s.wi, s.radiance, pdf);
      s.finite = false;
      valid = pdf > 0.0f;
      break;
    }
  }
  pdf = valid ? pdf : 0.0f;
  pdf = pdf * pmf;
  s.valid = valid && pdf > 0.0f;  // a non-finite radiance stays: the shader counts and drops its sample
  s.radiance = s.valid ? s.radiance : V3{0.0f, 0.0f, 0.0f};
  s.pdf = s.valid ? pdf : 0.0f;
  s.delta = s.delta && s.valid;
  return s;
}

// lightset.py LightSet.sample_li for one lane
inline Sample sample_li(const TrtLights& L, V3 p, V3 n, float u_select, float u0, float u1) {
  if (L.count == 0) return Sample{};
  int64_t light;
  float pmf;
  select(L, p, n, u_select, light, pmf);
  return sample_chosen(L, p, light, pmf, u0, u1);
}

constexpr double kGolden = 0.6180339887498949;
constexpr float kR2x = 0.7548776662466927f, kR2y = 0.5698402909980532f;

// lightset.py LightSet.sample_li_split for one lane (split.py sample_split): up to split_lights
// samples, one per occupied slot in slot order, written to out; returns how many
inline int sample_li_split(const TrtLights& L, V3 p, V3 n, float u_select, float u0, float u1, Sample* out,
                           lbvh::CutScratch& scratch) {
  const int m = L.split_lights;
  if (m <= 1 || L.count == 0) {
    out[0] = sample_li(L, p, n, u_select, u0, u1);
    return 1;
  }
  double pd[3], nd[3];
  as_double(p, pd);
  as_double(n, nd);
  int64_t lights[64];
  double pmfs[64];
  double us[64];
  for (int j = 0; j < m; ++j) {
    double v = static_cast<double>(u_select) + kGolden * static_cast<double>(j);
    v = v - std::floor(v / 1.0) * 1.0;
    us[j] = clamp(v, 0.0, kOneMinusEps);
    lights[j] = -1;
    pmfs[j] = 0.0;
  }
  const int64_t n_inf = L.num_infinite;
  if (n_inf && L.tree.num_nodes == 0) {
    bvh_sample(L, pd, nd, us[0], lights[0], pmfs[0]);
  } else {
    int first = 0;
    if (n_inf) {
      int64_t idx = static_cast<int64_t>(us[0] * static_cast<double>(n_inf));
      idx = idx > n_inf - 1 ? n_inf - 1 : idx;
      lights[0] = L.infinite[idx];
      pmfs[0] = 1.0 / static_cast<double>(n_inf);
      first = 1;
    }
    if (L.tree.num_nodes) {
      const int slots = m - first;
      lbvh::split_cut(L.tree, pd, nd, L.split_threshold, slots, scratch.cut.data(), scratch);
      for (int j = 0; j < slots; ++j) {
        const int64_t node = scratch.cut[j];
        if (node < 0) continue;
        int64_t leaf;
        double prob;
        lbvh::descend(L.tree, node, pd, nd, us[first + j], &leaf, &prob);
        lights[first + j] = leaf >= 0 ? L.leaf_light[leaf] : -1;
        pmfs[first + j] = prob;
      }
    }
  }
  int count = 0;
  for (int j = 0; j < m; ++j) {
    if (lights[j] < 0) continue;
    const float cj = static_cast<float>(j);
    float a = u0 + kR2x * cj, b = u1 + kR2y * cj;
    a = a - std::floor(a);
    b = b - std::floor(b);
    out[count++] = sample_chosen(L, p, lights[j], static_cast<float>(pmfs[j]), a, b);
  }
  return count;
}

// ------------------------------------------------------------------------------------------ scoring
// lightset.py LightSet.hit_emission for one lane: the radiance an area light sends back along the
// ray that hit it at x (normal ng), and the light-sampling pdf of that direction from prev_p
inline void hit_emission(const TrtLights& L, int64_t prim, V3 x, V3 ng, V3 d, V3 prev_p, V3 prev_n, V3& radiance,
                         float& pdf, lbvh::CutScratch& scratch) {
  radiance = V3{0.0f, 0.0f, 0.0f};
  pdf = 0.0f;
  if (L.count == 0 || prim < 0 || prim >= L.num_prims) return;
  const int64_t light = L.light_of_prim[prim];
  if (light < 0) return;
  const int64_t kind = L.kind[light], i = L.local[light];
  const bool front = dot(ng, d) < 0.0f;
  if (!front || (kind != kTriangle && kind != kSphere)) return;
  const V3 xp = x - prev_p;
  const float dist2 = dot(xp, xp);
  const float cos_l = clamp_min(std::fabs(dot(ng, d)), 1e-30f);
  float pdf_dir;
  if (kind == kTriangle) {
    radiance = load3(L.tri_radiance + 3 * i);
    pdf_dir = dist2 / (cos_l * clamp_min(L.tri_area[i], 1e-30f));
  } else {
    const float r = L.sph_radius[i];
    radiance = load3(L.sph_radiance + 3 * i);
    if (L.sphere_cone) {
      pdf_dir = sphere_cone_pdf_of_hit(prev_p, load3(L.sph_center + 3 * i), r, dist2, cos_l);
    } else {
      pdf_dir = dist2 / (cos_l * 4.0f * kPi * (r * r));
    }
  }
  pdf = pdf_dir * selection_pmf(L, prev_p, prev_n, light, scratch);
}

// lightset.py LightSet.escape_emission for one lane: the environments' radiance along d and their
// combined light-sampling pdf
inline void escape_emission(const TrtLights& L, V3 d, V3 prev_p, V3 prev_n, V3& radiance, float& pdf,
                            lbvh::CutScratch& scratch) {
  radiance = V3{0.0f, 0.0f, 0.0f};
  pdf = 0.0f;
  for (int64_t j = 0; j < L.num_environments; ++j) {
    V3 r;
    float pd;
    env_eval_pdf(L.environments[j], d, r, pd);
    radiance = radiance + r;
    pdf = pdf + pd * selection_pmf(L, prev_p, prev_n, L.offsets[kInfinite] + j, scratch);
  }
}

}  // namespace lights
}  // namespace trt
