// The materials of torchrt.materials for one lane: textures, microfacet distributions and every
// BSDF's eval, pdf and sample, in the local shading frame (+z the shading normal, Mitsuba 3's
// conventions: eval includes |cos theta_i|, pdf per unit solid angle, weight = eval / pdf).
//
// Each function follows the tensor code it names (torchrt/materials/{bsdfs,microfacet,dielectric,
// plastic,textures,table}.py) operation for operation where the tensor code works in float32, and
// in double where it works in float64 (conductor Fresnel, Beckmann slopes, normals drawn by D cos).
// tests/materials/test_native_bsdfs.py holds the two together lane by lane.
#pragma once

#include <cmath>
#include <complex>
#include <cstdint>

#include "trt_math.h"

extern "C" {
// torchrt/materials/native.py packs a MaterialTable's materials into these records.
struct TrtTexture {
  int32_t type;        // 0 checkerboard, 1 bitmap
  int32_t wrap;        // bitmap: 0 repeat, 1 mirror, 2 clamp
  int32_t nearest;     // bitmap: 1 nearest, 0 bilinear
  int32_t height, width;
  double to_uv[6];     // the affine map's first two rows: u' = m00 u + m01 v + m02, v' = m10 u + m11 v + m12
  float color0[3], color1[3];
  const float* data;   // bitmap: (H, W, 3) linear RGB
};

struct TrtMaterial {
  int32_t kind;            // trt::bsdf::Kind
  int32_t twosided;        // mirror both directions into the upper hemisphere first
  int32_t beckmann;        // microfacet distribution: 0 GGX, 1 Beckmann
  int32_t visible;         // sample visible normals (Mitsuba's sample_visible)
  int32_t has_fresnel;     // conductors: eta and k given (else a perfect mirror tint)
  int32_t delta_only;      // only delta lobes (smooth conductor, smooth dielectric)
  int32_t tex_colour;      // texture of the colour parameter, or -1
  int32_t tex_alpha;       // texture of the roughness, or -1
  int32_t tex_albedo;      // texture of the G-buffer albedo, or -1
  int32_t table;           // rough plastic: first of its 64 transmittance values in TrtMaterials::tables
  double alpha;            // roughness (>= 1e-4) when not textured
  double eta;              // dielectrics and plastics: int_ior / ext_ior
  double r_int;            // rough plastic: internal diffuse reflectance
  float colour[3];         // reflectance / specular_reflectance / diffuse_reflectance
  float cond_eta[3], cond_k[3];
  float albedo[3];         // the G-buffer albedo (without uv: a texture's mean)
  float albedo_factor[3];  // what the albedo texture is multiplied by
};

struct TrtMaterials {
  const TrtMaterial* materials;  // (M,)
  int64_t count;
  const TrtTexture* textures;
  int64_t num_textures;
  const float* tables;           // rough plastic transmittance tables, 64 floats each
  const int64_t* shape_material; // (num_shapes,) material of every shape
  int64_t num_shapes;
  int64_t num_regularized_half;  // > 0: the table holds regularized copies at m + half
};
}

namespace trt {
namespace bsdf {

enum Kind {
  kDiffuse = 0,
  kConductor = 1,
  kRoughConductor = 2,
  kDielectric = 3,
  kRoughDielectric = 4,
  kPlastic = 5,
  kRoughPlastic = 6,
};

constexpr float kPi = 3.14159265358979323846f;
constexpr float kTwoPi = 6.28318530717958647692f;

struct Sample {
  V3 wi{0.0f, 0.0f, 0.0f};
  V3 weight{0.0f, 0.0f, 0.0f};
  float pdf = 0.0f;
  bool valid = false;
  bool delta = false;
};

// ------------------------------------------------------------------------------------------ warps
// warps.py square_to_uniform_disk_concentric
inline void disk_concentric(float u0, float u1, float& x, float& y) {
  const float ax = 2.0f * u0 - 1.0f, ay = 2.0f * u1 - 1.0f;
  const bool use_x = std::fabs(ax) > std::fabs(ay);
  const float r = use_x ? ax : ay;
  const float safe_x = ax == 0.0f ? 1.0f : ax, safe_y = ay == 0.0f ? 1.0f : ay;
  const float theta = use_x ? 0.785398163397448309616f * (ay / safe_x)
                            : 1.57079632679489661923f - 0.785398163397448309616f * (ax / safe_y);
  const bool zero = ax == 0.0f && ay == 0.0f;
  double s, c;
  sincos_d(theta, s, c);
  x = zero ? 0.0f : r * static_cast<float>(c);
  y = zero ? 0.0f : r * static_cast<float>(s);
}

// warps.py square_to_cosine_hemisphere
inline V3 cosine_hemisphere(float u0, float u1) {
  float x, y;
  disk_concentric(u0, u1, x, y);
  float s = 0.0f;
  s += x * x;
  s += y * y;
  return V3{x, y, std::sqrt(clamp_min(1.0f - s, 0.0f))};
}

// ------------------------------------------------------------------------------------------ textures
inline int64_t wrap_index(int64_t i, int64_t size, int mode) {
  if (mode == 2) return i < 0 ? 0 : (i > size - 1 ? size - 1 : i);
  if (mode == 1) {
    int64_t period = i % (2 * size);
    period = period < 0 ? period + 2 * size : period;
    return period < size ? period : 2 * size - 1 - period;
  }
  const int64_t r = i % size;
  return r < 0 ? r + size : r;
}

// textures.py _bitmap: bilinear (or nearest) lookup in float64
inline V3 bitmap(const TrtTexture& t, double u, double v) {
  const int64_t h = t.height, w = t.width;
  auto texel = [&](int64_t x, int64_t y, double out[3]) {
    const float* p = t.data + 3 * (wrap_index(y, h, t.wrap) * w + wrap_index(x, w, t.wrap));
    out[0] = p[0], out[1] = p[1], out[2] = p[2];
  };
  double a[3], b[3], c[3], d[3];
  if (t.nearest) {
    texel(static_cast<int64_t>(std::floor(u * w)), static_cast<int64_t>(std::floor(v * h)), a);
    return V3{static_cast<float>(a[0]), static_cast<float>(a[1]), static_cast<float>(a[2])};
  }
  const double px = u * w - 0.5, py = v * h - 0.5;
  const double x0 = std::floor(px), y0 = std::floor(py);
  const double fx = px - x0, fy = py - y0;
  const int64_t ix = static_cast<int64_t>(x0), iy = static_cast<int64_t>(y0);
  texel(ix, iy, a);
  texel(ix + 1, iy, b);
  texel(ix, iy + 1, c);
  texel(ix + 1, iy + 1, d);
  float out[3];
  for (int k = 0; k < 3; ++k) {
    const double top = a[k] * (1 - fx) + b[k] * fx;
    const double bottom = c[k] * (1 - fx) + d[k] * fx;
    out[k] = static_cast<float>(top * (1 - fy) + bottom * fy);
  }
  return V3{out[0], out[1], out[2]};
}

// textures.py eval_texture (swap: checkerboard's eval_1 exchanges the colours, as Mitsuba's does)
inline V3 texture(const TrtTexture& t, float u_in, float v_in, bool swap = false) {
  const double u = static_cast<double>(u_in) * t.to_uv[0] + static_cast<double>(v_in) * t.to_uv[1] + t.to_uv[2];
  const double v = static_cast<double>(u_in) * t.to_uv[3] + static_cast<double>(v_in) * t.to_uv[4] + t.to_uv[5];
  if (t.type == 1) {
    // a bitmap whose coordinates are not finite reads texel 0 (the index cast of NaN is undefined)
    if (!(std::isfinite(u) && std::isfinite(v) && std::fabs(u) < 1e15 && std::fabs(v) < 1e15)) return bitmap(t, 0.0, 0.0);
    return bitmap(t, u, v);
  }
  const bool high_u = (u - std::floor(u)) > 0.5, high_v = (v - std::floor(v)) > 0.5;
  const bool same = (high_u == high_v) != swap;
  return same ? load3(t.color0) : load3(t.color1);
}

// textures.py eval_texture_1: the Rec. 709 luminance where a number is wanted
inline float texture_1(const TrtTexture& t, float u, float v) {
  const V3 c = texture(t, u, v, true);
  float s = 0.0f;
  s += c.x * 0.212671f;
  s += c.y * 0.715160f;
  s += c.z * 0.072169f;
  return s;
}

// ------------------------------------------------------------------------------------------ microfacets
// microfacet.py ggx_d / beckmann_d
inline float micro_d(V3 m, float alpha, bool beckmann) {
  const float cos2 = clamp_min(m.z * m.z, 1e-30f);
  const float sin2 = clamp_min(1.0f - cos2, 0.0f);
  const float a2 = alpha * alpha;
  const float tan2 = sin2 / cos2;
  float d;
  if (beckmann) {
    d = static_cast<float>(exp_d(-tan2 / a2)) / (kPi * a2 * cos2 * cos2);
  } else {
    const float t = 1.0f + tan2 / a2;
    d = 1.0f / (kPi * a2 * cos2 * cos2 * (t * t));
  }
  return m.z > 0.0f ? d : 0.0f;
}

// microfacet.py ggx_g1 / beckmann_g1 (Smith, separable; Beckmann's exact Lambda)
inline float micro_g1(V3 w, float alpha, bool beckmann) {
  if (beckmann) {
    const float cos2 = clamp_min(w.z * w.z, 0.0f);  // clamp(min=1e-300) is 0 in float32
    const float tan = std::sqrt(clamp_min(1.0f - cos2, 0.0f) / cos2);
    const float at = alpha * tan;
    const float a = 1.0f / clamp_min(at, 0.0f);
    const float e = static_cast<float>(exp_d(-(a * a)));
    const float lam_raw = 0.5f * (e / (a * 1.77245385090551602730f) - static_cast<float>(std::erfc(static_cast<double>(a))));
    const float lam = at > 0.0f ? lam_raw : 0.0f;
    return 1.0f / (1.0f + lam);
  }
  const float cos2 = clamp_min(w.z * w.z, 1e-30f);
  const float tan2 = clamp_min(1.0f - cos2, 0.0f) / cos2;
  const float a2 = alpha * alpha;
  const float lam = (-1.0f + std::sqrt(1.0f + a2 * tan2)) / 2.0f;
  return 1.0f / (1.0f + lam);
}

// dielectric.py smith_g1_oriented
inline float micro_g1_oriented(V3 v, V3 m, float alpha, bool beckmann) {
  return dot(v, m) * v.z > 0.0f ? micro_g1(v, alpha, beckmann) : 0.0f;
}

// microfacet.py ggx_sample_visible_normal (Heitz 2018), for wo.z > 0
inline V3 ggx_visible_normal(V3 wo, float u0, float u1, float a) {
  const V3 vh = normalize(V3{a * wo.x, a * wo.y, wo.z});
  const float lensq = vh.x * vh.x + vh.y * vh.y;
  const float inv = 1.0f / std::sqrt(clamp_min(lensq, 1e-30f));
  const V3 t1 = lensq > 0.0f ? V3{-vh.y * inv, vh.x * inv, 0.0f} : V3{1.0f, 0.0f, 0.0f};
  const V3 t2 = cross(vh, t1);
  const float r = std::sqrt(u0);
  const float phi = kTwoPi * u1;
  double s, c;
  sincos_d(phi, s, c);
  const float p1 = r * static_cast<float>(c);
  float p2 = r * static_cast<float>(s);
  const float sv = 0.5f * (1.0f + vh.z);
  p2 = (1.0f - sv) * std::sqrt(clamp_min(1.0f - p1 * p1, 0.0f)) + sv * p2;
  const float z = std::sqrt(clamp_min(1.0f - p1 * p1 - p2 * p2, 0.0f));
  const V3 nh = (p1 * t1 + p2 * t2) + z * vh;
  return normalize(V3{a * nh.x, a * nh.y, clamp_min(nh.z, 1e-7f)});
}

// erfinv in double: a rational first guess (Giles 2010) and two Newton steps
inline double erfinv_d(double y) {
  if (!(y > -1.0 && y < 1.0)) return y == 1.0 ? INFINITY : (y == -1.0 ? -INFINITY : NAN);
  double w = -log_d((1.0 - y) * (1.0 + y));
  double x;
  if (w < 6.25) {
    w -= 3.125;
    double p = -3.6444120640178196996e-21;
    p = -1.685059138182016589e-19 + p * w;
    p = 1.2858480715256400167e-18 + p * w;
    p = 1.115787767802518096e-17 + p * w;
    p = -1.333171662854620906e-16 + p * w;
    p = 2.0972767875968561637e-17 + p * w;
    p = 6.6376381343583238325e-15 + p * w;
    p = -4.0545662729752068639e-14 + p * w;
    p = -8.1519341976054721522e-14 + p * w;
    p = 2.6335093153082322977e-12 + p * w;
    p = -1.2975133253453532498e-11 + p * w;
    p = -5.4154120542946279317e-11 + p * w;
    p = 1.051212273321532285e-09 + p * w;
    p = -4.1126339803469836976e-09 + p * w;
    p = -2.9070369957882005086e-08 + p * w;
    p = 4.2347877827932403518e-07 + p * w;
    p = -1.3654692000834678645e-06 + p * w;
    p = -1.3882523362786468719e-05 + p * w;
    p = 0.0001867342080340571352 + p * w;
    p = -0.00074070253416626697512 + p * w;
    p = -0.0060336708714301490533 + p * w;
    p = 0.24015818242558961693 + p * w;
    p = 1.6536545626831027356 + p * w;
    x = p * y;
  } else if (w < 16.0) {
    w = std::sqrt(w) - 3.25;
    double p = 2.2137376921775787049e-09;
    p = 9.0756561938885390979e-08 + p * w;
    p = -2.7517406297064545428e-07 + p * w;
    p = 1.8239629214389227755e-08 + p * w;
    p = 1.5027403968909827627e-06 + p * w;
    p = -4.013867526981545969e-06 + p * w;
    p = 2.9234449089955446044e-06 + p * w;
    p = 1.2475304481671778723e-05 + p * w;
    p = -4.7318229009055733981e-05 + p * w;
    p = 6.8284851459573175448e-05 + p * w;
    p = 2.4031110387097893999e-05 + p * w;
    p = -0.0003550375203628474796 + p * w;
    p = 0.00095328937973738049703 + p * w;
    p = -0.0016882755560235047313 + p * w;
    p = 0.0024914420961078508066 + p * w;
    p = -0.0037512085075692412107 + p * w;
    p = 0.005370914553590063617 + p * w;
    p = 1.0052589676941592334 + p * w;
    p = 3.0838856104922207635 + p * w;
    x = p * y;
  } else {
    w = std::sqrt(w) - 5.0;
    double p = -2.7109920616438573243e-11;
    p = -2.5556418169965252055e-10 + p * w;
    p = 1.5076572693500548083e-09 + p * w;
    p = -3.7894654401267369937e-09 + p * w;
    p = 7.6157012080783393804e-09 + p * w;
    p = -1.4960026627149240478e-08 + p * w;
    p = 2.9147953450901080826e-08 + p * w;
    p = -6.7711997758452339498e-08 + p * w;
    p = 2.2900482228026654717e-07 + p * w;
    p = -9.9298272942317002539e-07 + p * w;
    p = 4.5260625972231537039e-06 + p * w;
    p = -1.9681778105531670567e-05 + p * w;
    p = 7.5995277030017761139e-05 + p * w;
    p = -0.00021503011930044477347 + p * w;
    p = -0.00013871931833623122026 + p * w;
    p = 1.0103004648645343977 + p * w;
    p = 4.8499064014085844221 + p * w;
    x = p * y;
  }
  for (int i = 0; i < 2; ++i) x = x - (std::erf(x) - y) / (1.12837916709551257390 * exp_d(-x * x));
  return x;
}

// microfacet.py _beckmann_slopes_unit (float64): the visible slopes of unit-roughness Beckmann
inline void beckmann_slopes_unit(double cos_theta, double u1_in, double u2_in, double& sx, double& sy) {
  const double sqrt_pi = 1.77245385090551602730;
  const double cos_t = clamp(cos_theta, -1.0, 1.0);
  const double sin_t = std::sqrt(clamp_min(1.0 - cos_t * cos_t, 0.0));
  const double tan_t = sin_t / clamp_min(cos_t, 1e-300);
  const double cot_t = cos_t / clamp_min(sin_t, 1e-300);
  const double u1 = clamp(u1_in, 1e-6, 1.0 - 1e-6), u2 = clamp(u2_in, 1e-6, 1.0 - 1e-6);
  const double top = std::erf(cot_t);
  double x = top - (top + 1.0) * std::erf(std::sqrt(-log_d(u1)));
  const double target = u1 * (1.0 + top + tan_t * exp_d(-cot_t * cot_t) / sqrt_pi);
  for (int i = 0; i < 3; ++i) {
    const double slope = erfinv_d(x);
    const double value = 1.0 + x + tan_t * exp_d(-slope * slope) / sqrt_pi - target;
    x = x - value / (1.0 - slope * tan_t);
  }
  sx = erfinv_d(clamp(x, -1.0 + 1e-15, 1.0 - 1e-15));
  sy = erfinv_d(2.0 * u2 - 1.0);
}

// microfacet.py beckmann_sample_visible_normal (Heitz and d'Eon 2014, Jakob 2014)
inline V3 beckmann_visible_normal(V3 wo, float u0, float u1, double a) {
  double w0 = a * wo.x, w1 = a * wo.y, w2 = wo.z;
  double len = 0.0;
  len += w0 * w0;
  len += w1 * w1;
  len += w2 * w2;
  len = std::sqrt(len);
  len = len > 1e-12 ? len : 1e-12;
  w0 /= len, w1 /= len, w2 /= len;
  const double sin_t = std::sqrt(w0 * w0 + w1 * w1);
  const bool flat = sin_t > 1e-12;
  const double cos_p = flat ? w0 / clamp_min(sin_t, 1e-300) : 1.0;
  const double sin_p = flat ? w1 / clamp_min(sin_t, 1e-300) : 0.0;
  double sx, sy;
  beckmann_slopes_unit(w2, u0, u1, sx, sy);
  const double tx = (cos_p * sx - sin_p * sy) * a, ty = (sin_p * sx + cos_p * sy) * a;
  double ml = 0.0;
  ml += tx * tx;
  ml += ty * ty;
  ml += 1.0;
  ml = std::sqrt(ml);
  ml = ml > 1e-12 ? ml : 1e-12;
  return V3{static_cast<float>(-tx / ml), static_cast<float>(-ty / ml), static_cast<float>(1.0 / ml)};
}

inline double log1p_d(double x) {
  const double u = 1.0 + x;
  return u == 1.0 ? x : log_d(u) * x / (u - 1.0);
}

// microfacet.py sample_normal: visible from wo, or drawn by D cos (float64) when not `visible`
inline V3 sample_normal(V3 wo, float u0, float u1, float alpha_f, double alpha_d, bool beckmann, bool visible) {
  if (visible) return beckmann ? beckmann_visible_normal(wo, u0, u1, alpha_d) : ggx_visible_normal(wo, u0, u1, alpha_f);
  const double a2 = alpha_d * alpha_d;
  const double v0 = clamp_max(static_cast<double>(u0), 1.0 - 1e-12);
  const double tan2 = beckmann ? -a2 * log1p_d(-v0) : a2 * v0 / (1.0 - v0);
  const double c = 1.0 / std::sqrt(1.0 + tan2);
  const double s = std::sqrt(clamp_min(1.0 - c * c, 0.0));
  double sp, cp;
  sincos_d(6.28318530717958647692 * static_cast<double>(u1), sp, cp);
  return V3{static_cast<float>(s * cp), static_cast<float>(s * sp), static_cast<float>(c)};
}

// microfacet.py normal_pdf: the density of sample_normal per unit solid angle of m
inline float normal_pdf(V3 wo, V3 m, float alpha, bool beckmann, bool visible) {
  if (!visible) return micro_d(m, alpha, beckmann) * clamp_min(m.z, 0.0f);
  const float cos_o = clamp_min(wo.z, 1e-30f);
  const float d = clamp_min(dot(wo, m), 0.0f);
  const float v = micro_g1(wo, alpha, beckmann) * d * micro_d(m, alpha, beckmann) / cos_o;
  return wo.z > 0.0f ? v : 0.0f;
}

// ------------------------------------------------------------------------------------------ Fresnel
struct Fresnel {
  float f, cos_t, eta_it, eta_ti;
};

// dielectric.py fresnel_dielectric (eta = int_ior / ext_ior, as the double the tensor code holds)
inline Fresnel fresnel_dielectric(float cos_i, double eta) {
  const bool outside = cos_i >= 0.0f;
  const float e = static_cast<float>(eta), inv_e = static_cast<float>(1.0 / eta);
  const float eta_it = outside ? e : inv_e, eta_ti = outside ? inv_e : e;
  const float cos_t2 = 1.0f - (1.0f - cos_i * cos_i) * eta_ti * eta_ti;
  const float ci = std::fabs(cos_i);
  const float ct = std::sqrt(clamp_min(cos_t2, 0.0f));
  const float a_s = (ci - eta_it * ct) / clamp_min(ci + eta_it * ct, 1e-30f);
  const float a_p = (ct - eta_it * ci) / clamp_min(ct + eta_it * ci, 1e-30f);
  float f = 0.5f * (a_s * a_s + a_p * a_p);
  f = ci == 0.0f ? 1.0f : f;
  if (eta == 1.0) f = 0.0f;
  return Fresnel{f, outside ? -ct : ct, eta_it, eta_ti};
}

// bsdfs.py conductor_fresnel (pbrt-v4 FrComplex, in complex double)
inline V3 conductor_fresnel(float cos_i, const float* eta, const float* k) {
  const double c = clamp(static_cast<double>(cos_i), 0.0, 1.0);
  float out[3];
  for (int ch = 0; ch < 3; ++ch) {
    const std::complex<double> n(eta[ch], k[ch]);
    const std::complex<double> cc(c, 0.0);
    const std::complex<double> sin2 = 1.0 - cc * cc;
    const std::complex<double> sin2_t = sin2 / (n * n);
    const std::complex<double> cos_t = std::sqrt(1.0 - sin2_t);
    const std::complex<double> r_parl = (n * cc - cos_t) / (n * cc + cos_t);
    const std::complex<double> r_perp = (cc - n * cos_t) / (cc + n * cos_t);
    out[ch] = static_cast<float>((std::norm(r_parl) + std::norm(r_perp)) / 2.0);
  }
  return V3{out[0], out[1], out[2]};
}

// plastic.py fresnel_diffuse_reflectance (Egan and Hilgeman; d'Eon and Irving)
inline double fresnel_diffuse_reflectance(double eta) {
  if (eta < 1.0) return -1.4399 * eta * eta + 0.7099 * eta + 0.6681 + 0.0636 / eta;
  const double c[6] = {0.919317, -3.4793, 6.75335, -7.80989, 4.98554, -1.36881};
  double s = 0.0, p = 1.0;
  for (int k = 0; k < 6; ++k) {
    s += c[k] * p;
    p /= eta;
  }
  return s;
}

// ------------------------------------------------------------------------------------------ the materials
struct Params {
  V3 colour;
  float alpha;
  double alpha_d;
};

inline Params params(const TrtMaterials& ms, const TrtMaterial& m, float u, float v) {
  Params p;
  p.colour = m.tex_colour >= 0 ? texture(ms.textures[m.tex_colour], u, v) : load3(m.colour);
  if (m.tex_alpha >= 0) {
    p.alpha = clamp_min(texture_1(ms.textures[m.tex_alpha], u, v), 1e-4f);
    p.alpha_d = p.alpha;
  } else {
    p.alpha = static_cast<float>(m.alpha);
    p.alpha_d = m.alpha;
  }
  return p;
}

inline bool same_side(V3 wo, V3 wi) { return wo.z > 0.0f && wi.z > 0.0f; }

inline float mean3(V3 c) { return hsum(c) / 3.0f; }

// -- rough conductor (bsdfs.py)
inline V3 rough_conductor_f(const TrtMaterial& m, const Params& p, V3 wo, V3 wi) {
  const bool ok = same_side(wo, wi);
  const V3 h = normalize(wo + wi);
  const float cos_o = clamp_min(wo.z, 1e-30f);
  const bool bk = m.beckmann != 0;
  const float g = micro_g1(wo, p.alpha, bk) * micro_g1(wi, p.alpha, bk);
  float value = micro_d(h, p.alpha, bk) * g / (4.0f * cos_o);
  value = ok ? value : 0.0f;
  const V3 fr = m.has_fresnel ? conductor_fresnel(dot(wo, h), m.cond_eta, m.cond_k) : V3{1.0f, 1.0f, 1.0f};
  return fr * value;
}
inline float rough_conductor_pdf(const TrtMaterial& m, const Params& p, V3 wo, V3 wi) {
  const bool ok = same_side(wo, wi);
  const V3 h = normalize(wo + wi);
  const float d = clamp_min(std::fabs(dot(wo, h)), 1e-30f);
  const float pdf = normal_pdf(wo, h, p.alpha, m.beckmann != 0, m.visible != 0) / (4.0f * d);
  return ok ? pdf : 0.0f;
}

// -- rough dielectric (dielectric.py)
inline void half_vector(double eta, V3 wo, V3 wi, V3& h, bool& refl, float& eta_rel) {
  refl = wo.z * wi.z > 0.0f;
  eta_rel = wo.z > 0.0f ? static_cast<float>(eta) : static_cast<float>(1.0 / eta);
  const float scale = refl ? 1.0f : eta_rel;
  h = normalize(wo + wi * scale);
  h = h.z < 0.0f ? -h : h;
}
inline float rough_dielectric_value(const TrtMaterial& m, const Params& p, V3 wo, V3 wi) {
  V3 h;
  bool refl;
  float eta_rel;
  half_vector(m.eta, wo, wi, h, refl, eta_rel);
  const bool bk = m.beckmann != 0;
  const float cos_o = wo.z;
  const float dot_o = dot(wo, h), dot_i = dot(wi, h);
  const float d = micro_d(h, p.alpha, bk);
  const float f = fresnel_dielectric(dot_o, m.eta).f;
  const float g = micro_g1_oriented(wo, h, p.alpha, bk) * micro_g1_oriented(wi, h, p.alpha, bk);
  const float safe = cos_o == 0.0f ? 1.0f : cos_o;
  const float v_r = f * d * g / (4.0f * std::fabs(safe));
  const float t = dot_o + eta_rel * dot_i;
  const float den = t * t;
  const float v_t = std::fabs((1.0f - f) * d * g * dot_o * dot_i / (safe * clamp_min(den, 1e-30f)));
  const float value = refl ? v_r : v_t;
  return cos_o != 0.0f ? value : 0.0f;
}
inline float rough_dielectric_pdf_terms(const TrtMaterial& m, const Params& p, V3 wo, V3 wi, V3 h, bool refl,
                                        float eta_rel) {
  const float dot_o = dot(wo, h), dot_i = dot(wi, h);
  const bool ok = wo.z != 0.0f && dot_o * wo.z > 0.0f && dot_i * wi.z > 0.0f;
  const float sign = wo.z < 0.0f ? -1.0f : 1.0f;
  const float pdf_m = normal_pdf(wo * sign, h, p.alpha, m.beckmann != 0, m.visible != 0);
  const float f = fresnel_dielectric(dot_o, m.eta).f;
  const float prob = refl ? f : 1.0f - f;
  const float jac_r = 1.0f / clamp_min(std::fabs(4.0f * dot_i), 1e-30f);
  const float t = dot_o + eta_rel * dot_i;
  const float jac_t = std::fabs(eta_rel * eta_rel * dot_i / clamp_min(t * t, 1e-30f));
  const float pdf = pdf_m * prob * (refl ? jac_r : jac_t);
  return ok ? pdf : 0.0f;
}
inline float rough_dielectric_pdf(const TrtMaterial& m, const Params& p, V3 wo, V3 wi) {
  V3 h;
  bool refl;
  float eta_rel;
  half_vector(m.eta, wo, wi, h, refl, eta_rel);
  return rough_dielectric_pdf_terms(m, p, wo, wi, h, refl, eta_rel);
}

// -- plastic (plastic.py)
inline float plastic_prob_diffuse(V3 colour, float f_o) {
  const float sw = 1.0f / (1.0f + mean3(colour));
  const float p_s = f_o * sw, p_d = (1.0f - f_o) * (1.0f - sw);
  return p_d / (p_s + p_d);
}
inline V3 plastic_f(const TrtMaterial& m, const Params& p, V3 wo, V3 wi) {
  const bool ok = same_side(wo, wi);
  const float f_o = fresnel_dielectric(wo.z, m.eta).f, f_i = fresnel_dielectric(wi.z, m.eta).f;
  float s = clamp_min(wi.z, 0.0f) / kPi * (1.0f - f_o) * (1.0f - f_i) / static_cast<float>(m.eta * m.eta);
  s = ok ? s : 0.0f;
  const float inv = static_cast<float>(1.0 - fresnel_diffuse_reflectance(1.0 / m.eta));
  return (p.colour / inv) * s;
}
inline float plastic_pdf(const TrtMaterial& m, const Params& p, V3 wo, V3 wi) {
  const bool ok = same_side(wo, wi);
  const float p_d = plastic_prob_diffuse(p.colour, fresnel_dielectric(wo.z, m.eta).f);
  const float pdf = p_d * clamp_min(wi.z / kPi, 0.0f);
  return ok ? pdf : 0.0f;
}

// -- rough plastic (plastic.py)
inline float lerp_table(const float* table, float x) {
  const float xs = clamp(x, 0.0f, 1.0f) * 63.0f;
  const int64_t idx = xs >= 62.0f ? 62 : (xs > 0.0f ? static_cast<int64_t>(xs) : 0);  // NaN: 0
  const float t = xs - static_cast<float>(idx);
  return table[idx] * (1.0f - t) + table[idx + 1] * t;
}
inline float rough_prob_specular(V3 colour, float t_o) {
  const float sw = 1.0f / (1.0f + mean3(colour));
  const float p_s = (1.0f - t_o) * sw, p_d = t_o * (1.0f - sw);
  return p_s / (p_s + p_d);
}
inline void rough_plastic_eval_pdf(const TrtMaterials& ms, const TrtMaterial& m, const Params& p, V3 wo, V3 wi,
                                   V3& f_out, float& pdf_out) {
  const bool ok = same_side(wo, wi);
  const float* table = ms.tables + m.table;
  const bool bk = m.beckmann != 0;
  const V3 h = normalize(wo + wi);
  const float cos_o = clamp_min(wo.z, 1e-30f);
  float d_g1 = micro_d(h, p.alpha, bk) * micro_g1_oriented(wo, h, p.alpha, bk) / (4.0f * cos_o);
  const float spec = fresnel_dielectric(dot(wo, h), m.eta).f * d_g1 * micro_g1_oriented(wi, h, p.alpha, bk);
  if (!m.visible) d_g1 = normal_pdf(wo, h, p.alpha, bk, false) / (4.0f * clamp_min(std::fabs(dot(wo, h)), 1e-30f));
  const float t_o = lerp_table(table, wo.z), t_i = lerp_table(table, wi.z);
  const float diff = wi.z / kPi * t_o * t_i / static_cast<float>(m.eta * m.eta);
  const float p_s = rough_prob_specular(p.colour, t_o);
  const float pdf = p_s * d_g1 + (1.0f - p_s) * clamp_min(wi.z / kPi, 0.0f);
  const float s_ok = ok ? spec : 0.0f, d_ok = ok ? diff : 0.0f;
  pdf_out = ok ? pdf : 0.0f;
  const V3 base = p.colour / static_cast<float>(1.0 - m.r_int);
  f_out = V3{s_ok, s_ok, s_ok} + base * d_ok;
}

// ------------------------------------------------------------------------------------------ dispatch
// table.py MaterialTable.eval_pdf for one lane (material -1: nothing)
inline void eval_pdf(const TrtMaterials& ms, int64_t mat, V3 wo_in, V3 wi_in, float u, float v, V3& f, float& pdf) {
  f = V3{0.0f, 0.0f, 0.0f};
  pdf = 0.0f;
  if (mat < 0) return;
  const TrtMaterial& m = ms.materials[mat];
  V3 wo = wo_in, wi = wi_in;
  if (m.twosided && wo.z < 0.0f) {
    wo.z = -wo.z;
    wi.z = -wi.z;
  }
  const Params p = params(ms, m, u, v);
  switch (m.kind) {
    case kDiffuse: {
      const float c = same_side(wo, wi) ? wi.z : 0.0f;
      f = p.colour * (c / kPi);
      pdf = same_side(wo, wi) ? wi.z / kPi : 0.0f;
      break;
    }
    case kRoughConductor:
      f = p.colour * rough_conductor_f(m, p, wo, wi);
      pdf = rough_conductor_pdf(m, p, wo, wi);
      break;
    case kRoughDielectric: {
      const float value = rough_dielectric_value(m, p, wo, wi);
      f = V3{value, value, value};
      pdf = rough_dielectric_pdf(m, p, wo, wi);
      break;
    }
    case kPlastic:
      f = plastic_f(m, p, wo, wi);
      pdf = plastic_pdf(m, p, wo, wi);
      break;
    case kRoughPlastic:
      rough_plastic_eval_pdf(ms, m, p, wo, wi, f, pdf);
      break;
    default:  // smooth conductor and dielectric: delta lobes only
      break;
  }
}

inline V3 reflect_z(V3 w) { return V3{-w.x, -w.y, w.z}; }
inline V3 reflect_m(V3 w, V3 m) { return (2.0f * dot(w, m)) * m - w; }

// table.py MaterialTable.sample for one lane: the material's own sampling, then the table's checks
inline Sample sample(const TrtMaterials& ms, int64_t mat, V3 wo_in, float u_lobe, float u0, float u1, float u,
                     float v) {
  Sample s;
  if (mat < 0) return s;
  const TrtMaterial& m = ms.materials[mat];
  const bool below = m.twosided && wo_in.z < 0.0f;
  const V3 wo = below ? V3{wo_in.x, wo_in.y, -wo_in.z} : wo_in;
  const Params p = params(ms, m, u, v);
  const bool bk = m.beckmann != 0;
  switch (m.kind) {
    case kDiffuse: {
      s.wi = cosine_hemisphere(u0, u1);
      s.pdf = same_side(wo, s.wi) ? s.wi.z / kPi : 0.0f;
      s.valid = s.pdf > 0.0f;
      s.weight = s.valid ? p.colour : V3{0.0f, 0.0f, 0.0f};
      break;
    }
    case kConductor: {
      s.wi = reflect_z(wo);
      s.valid = wo.z > 0.0f;
      const V3 fr = m.has_fresnel ? p.colour * conductor_fresnel(wo.z, m.cond_eta, m.cond_k) : p.colour;
      s.weight = s.valid ? fr : V3{0.0f, 0.0f, 0.0f};
      s.pdf = s.valid ? 1.0f : 0.0f;
      s.delta = s.valid;
      break;
    }
    case kRoughConductor: {
      const V3 h = sample_normal(wo, u0, u1, p.alpha, p.alpha_d, bk, m.visible != 0);
      s.wi = reflect_m(wo, h);
      const float pdf = rough_conductor_pdf(m, p, wo, s.wi);
      s.valid = pdf > 0.0f && same_side(wo, s.wi);
      const V3 f = rough_conductor_f(m, p, wo, s.wi);
      s.weight = s.valid ? f / clamp_min(pdf, 1e-30f) : V3{0.0f, 0.0f, 0.0f};
      s.weight = s.weight * p.colour;
      s.pdf = s.valid ? pdf : 0.0f;
      break;
    }
    case kDielectric: {
      const Fresnel fr = fresnel_dielectric(wo.z, m.eta);
      const bool sel_r = u_lobe <= fr.f;
      s.wi = sel_r ? reflect_z(wo) : V3{-fr.eta_ti * wo.x, -fr.eta_ti * wo.y, fr.cos_t};
      const float pdf = sel_r ? fr.f : 1.0f - fr.f;
      s.valid = pdf > 0.0f;
      float w = sel_r ? 1.0f : fr.eta_ti * fr.eta_ti;
      w = s.valid ? w : 0.0f;
      s.weight = V3{w, w, w};
      s.pdf = s.valid ? pdf : 0.0f;
      s.delta = true;
      break;
    }
    case kRoughDielectric: {
      const float sign = wo.z < 0.0f ? -1.0f : 1.0f;
      const V3 h = sample_normal(wo * sign, u0, u1, p.alpha, p.alpha_d, bk, m.visible != 0);
      const float dot_o = dot(wo, h);
      const Fresnel fr = fresnel_dielectric(dot_o, m.eta);
      const bool sel_r = u_lobe <= fr.f;
      s.wi = sel_r ? reflect_m(wo, h) : h * (dot_o * fr.eta_ti + fr.cos_t) - wo * fr.eta_ti;
      const float pdf = rough_dielectric_pdf_terms(m, p, wo, s.wi, h, sel_r, fr.eta_it);
      float weight;
      if (m.visible) {
        weight = micro_g1_oriented(s.wi, h, p.alpha, bk) * (sel_r ? 1.0f : fr.eta_ti * fr.eta_ti);
      } else {
        const float value = rough_dielectric_value(m, p, wo, s.wi);
        weight = pdf > 0.0f ? value / clamp_min(pdf, 1e-30f) : 0.0f;
      }
      s.valid = wo.z != 0.0f && weight > 0.0f && pdf > 0.0f;
      const float w = s.valid ? weight : 0.0f;
      s.weight = V3{w, w, w};
      s.pdf = s.valid ? pdf : 0.0f;
      break;
    }
    case kPlastic: {
      const float f_o = fresnel_dielectric(wo.z, m.eta).f;
      const float p_d = plastic_prob_diffuse(p.colour, f_o);
      const float p_s = 1.0f - p_d;
      const bool spec = u_lobe < p_s;
      s.wi = spec ? reflect_z(wo) : cosine_hemisphere(u0, u1);
      const bool ok = same_side(wo, s.wi);
      const float pdf = spec ? p_s : p_d * clamp_min(s.wi.z / kPi, 0.0f);
      s.valid = ok && pdf > 0.0f;
      const V3 f_d = plastic_f(m, p, wo, s.wi) / clamp_min(pdf, 1e-30f);
      const float fs = f_o / clamp_min(p_s, 1e-30f);
      const V3 w = spec ? V3{fs, fs, fs} : f_d;
      s.weight = s.valid ? w : V3{0.0f, 0.0f, 0.0f};
      s.pdf = s.valid ? pdf : 0.0f;
      s.delta = spec;
      break;
    }
    case kRoughPlastic: {
      const float p_s = rough_prob_specular(p.colour, lerp_table(ms.tables + m.table, wo.z));
      const bool spec = u_lobe < p_s;
      const V3 h = sample_normal(wo, u0, u1, p.alpha, p.alpha_d, bk, m.visible != 0);
      s.wi = spec ? reflect_m(wo, h) : cosine_hemisphere(u0, u1);
      V3 f;
      float pdf;
      rough_plastic_eval_pdf(ms, m, p, wo, s.wi, f, pdf);
      s.valid = same_side(wo, s.wi) && pdf > 0.0f;
      s.weight = s.valid ? f / clamp_min(pdf, 1e-30f) : V3{0.0f, 0.0f, 0.0f};
      s.pdf = s.valid ? pdf : 0.0f;
      break;
    }
    default:
      break;
  }
  if (below) s.wi.z = -s.wi.z;
  const bool ok = s.valid && finite3(s.weight) && finite3(s.wi) && s.pdf > 0.0f;
  s.weight = ok ? s.weight : V3{0.0f, 0.0f, 0.0f};
  s.pdf = ok ? s.pdf : 0.0f;
  s.delta = s.delta && ok;
  s.valid = ok;
  return s;
}

// table.py MaterialTable.albedo for one lane
inline V3 albedo(const TrtMaterials& ms, int64_t mat, float u, float v, bool with_uv) {
  if (mat < 0) return V3{0.0f, 0.0f, 0.0f};
  const TrtMaterial& m = ms.materials[mat];
  if (with_uv && m.tex_albedo >= 0) return texture(ms.textures[m.tex_albedo], u, v) * load3(m.albedo_factor);
  return load3(m.albedo);
}

inline bool delta_only(const TrtMaterials& ms, int64_t mat) { return mat >= 0 && ms.materials[mat].delta_only != 0; }

// table.py material_of and regularized_id
inline int64_t material_of(const TrtMaterials& ms, int64_t shape) {
  if (shape < 0) return -1;
  if (ms.num_shapes == 0) return 0;
  return ms.shape_material[shape];
}
inline int64_t regularized(const TrtMaterials& ms, int64_t mat, bool flag) {
  return (flag && mat >= 0 && ms.num_regularized_half > 0) ? mat + ms.num_regularized_half : mat;
}

}  // namespace bsdf
}  // namespace trt
