// Small vectors and the transcendental functions of the shading kernels, written so that every
// instruction set computes the same bits.
//
// The kernels are built with -ffp-contract=off and without -ffast-math, so +, -, *, / and sqrt are
// IEEE operations in the order the source spells them. The C library's sin, cos, exp, log, atan2
// and acos are not used: their vector variants (and glibc's FMA variants) differ between CPUs in the
// last bit, and a loop calling them does not vectorize. The functions below evaluate in double
// precision with fixed polynomials (Cody-Waite range reduction, coefficients of fdlibm and Cephes),
// select instead of branching, and round once to float where a float is wanted: within one float32
// ulp of the correctly rounded result (so of torch's, within two), and identical on SSE2, AVX2 and
// AVX-512 builds. tests/native/test_math.py holds them to std:: in double and to torch in float.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>

namespace trt {

// ------------------------------------------------------------------------------------------ V3
struct V3 {
  float x, y, z;
};

inline V3 v3(float x, float y, float z) { return V3{x, y, z}; }
inline V3 operator+(V3 a, V3 b) { return V3{a.x + b.x, a.y + b.y, a.z + b.z}; }
inline V3 operator-(V3 a, V3 b) { return V3{a.x - b.x, a.y - b.y, a.z - b.z}; }
inline V3 operator-(V3 a) { return V3{-a.x, -a.y, -a.z}; }
inline V3 operator*(V3 a, float s) { return V3{a.x * s, a.y * s, a.z * s}; }
inline V3 operator*(float s, V3 a) { return V3{s * a.x, s * a.y, s * a.z}; }
inline V3 operator*(V3 a, V3 b) { return V3{a.x * b.x, a.y * b.y, a.z * b.z}; }
inline V3 operator/(V3 a, float s) { return V3{a.x / s, a.y / s, a.z / s}; }
// torch's sum over a dimension of 3 (from +0, in index order): (a * b).sum(1)
inline float dot(V3 a, V3 b) {
  float s = 0.0f;
  s += a.x * b.x;
  s += a.y * b.y;
  s += a.z * b.z;
  return s;
}
inline float hsum(V3 a) {
  float s = 0.0f;
  s += a.x;
  s += a.y;
  s += a.z;
  return s;
}
// torch.linalg.cross
inline V3 cross(V3 a, V3 b) { return V3{a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
inline float length(V3 a) { return std::sqrt(dot(a, a)); }
// torch.nn.functional.normalize(v, dim=1): v / max(|v|, 1e-12)
inline V3 normalize(V3 a) {
  const float n = length(a);
  return a / (n > 1e-12f ? n : 1e-12f);
}
inline V3 select(bool c, V3 a, V3 b) { return V3{c ? a.x : b.x, c ? a.y : b.y, c ? a.z : b.z}; }
inline V3 load3(const float* p) { return V3{p[0], p[1], p[2]}; }
inline void store3(float* p, V3 a) {
  p[0] = a.x;
  p[1] = a.y;
  p[2] = a.z;
}
inline float maxc(V3 a) { return std::fmax(std::fmax(a.x, a.y), a.z); }

// torch.clamp(min=lo): NaN stays NaN
inline float clamp_min(float x, float lo) { return x < lo ? lo : x; }
inline double clamp_min(double x, double lo) { return x < lo ? lo : x; }
inline float clamp_max(float x, float hi) { return x > hi ? hi : x; }
inline double clamp_max(double x, double hi) { return x > hi ? hi : x; }
inline float clamp(float x, float lo, float hi) { return clamp_max(clamp_min(x, lo), hi); }
inline double clamp(double x, double lo, double hi) { return clamp_max(clamp_min(x, lo), hi); }

inline bool finite3(V3 a) { return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z); }

// ------------------------------------------------------------------------------------------ rounding
// round-half-even of |x| < 2^51 by the 1.5 * 2^52 trick (vectorizes where nearbyint does not)
inline double round_even(double x) {
  const double big = 6755399441055744.0;
  return (x + big) - big;
}

// ------------------------------------------------------------------------------------------ sin, cos
namespace detail {
// fdlibm __kernel_sin / __kernel_cos on [-pi/4, pi/4]
inline double kernel_sin(double x) {
  const double z = x * x;
  const double r = 8.33333333332248946124e-03 +
                   z * (-1.98412698298579493134e-04 +
                        z * (2.75573137070700676789e-06 + z * (-2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)));
  return x + x * z * (-1.66666666666666324348e-01 + z * r);
}
inline double kernel_cos(double x) {
  const double z = x * x;
  const double r = z * (4.16666666666666019037e-02 +
                        z * (-1.38888888888741095749e-03 +
                             z * (2.48015872894767294178e-05 +
                                  z * (-2.75573143513906633035e-07 +
                                       z * (2.08757232129817482790e-09 + z * -1.13596475577881948265e-11)))));
  return 1.0 - 0.5 * z + z * r;
}
// x - k pi/2 in three parts (Cody-Waite; exact enough for |x| < 2^20)
inline double reduce_half_pi(double x, double& k) {
  k = round_even(x * 6.36619772367581382433e-01);
  double r = x - k * 1.57079632673412561417e+00;
  r = r - k * 6.07710050630396597660e-11;
  r = r - k * 2.02226624871116645580e-21;
  return r;
}
}  // namespace detail

inline void sincos_d(double x, double& s, double& c) {
  double k;
  const double r = detail::reduce_half_pi(x, k);
  const double ks = detail::kernel_sin(r), kc = detail::kernel_cos(r);
  const int64_t q = static_cast<int64_t>(k) & 3;
  const double s0 = (q & 1) ? kc : ks;
  const double c0 = (q & 1) ? ks : kc;
  s = (q & 2) ? -s0 : s0;
  c = ((q + 1) & 2) ? -c0 : c0;
}
inline double sin_d(double x) {
  double s, c;
  sincos_d(x, s, c);
  return s;
}
inline double cos_d(double x) {
  double s, c;
  sincos_d(x, s, c);
  return c;
}
inline float sin_f(float x) { return static_cast<float>(sin_d(x)); }
inline float cos_f(float x) { return static_cast<float>(cos_d(x)); }

// ------------------------------------------------------------------------------------------ atan2, acos
namespace detail {
// Cephes atan on [0, tan(pi/8)] after the usual reductions (relative error ~1e-16): x + x z P(z) / Q(z)
inline double atan_reduced(double x) {
  const double z = x * x;
  double p = -8.750608600031904122785e-01;
  p = p * z + -1.615753718733365076637e+01;
  p = p * z + -7.500855792314704667340e+01;
  p = p * z + -1.228866684490136173410e+02;
  p = p * z + -6.485021904942025371773e+01;
  double q = z + 2.485846490142306297962e+01;
  q = q * z + 1.650270098316988542046e+02;
  q = q * z + 4.328810604912902668951e+02;
  q = q * z + 4.853903996359136964868e+02;
  q = q * z + 1.945506571482613964425e+02;
  return x + x * (z * p / q);
}
// atan(a) for a >= 0
inline double atan_pos(double a) {
  const bool big = a > 2.41421356237309504880;     // tan(3 pi / 8)
  const bool mid = !big && a > 0.66;               // Cephes' switch point
  const double safe = a > 0.0 ? a : 1.0;
  const double x = big ? -1.0 / safe : (mid ? (a - 1.0) / (a + 1.0) : a);
  const double y0 = big ? 1.57079632679489661923 : (mid ? 0.78539816339744830962 : 0.0);
  const double corr = big ? 3.061616997868382943065e-17 : (mid ? 1.530808498934191471533e-17 : 0.0);
  return y0 + (atan_reduced(x) + corr);
}
}  // namespace detail

// atan2(y, x) in (-pi, pi], std::atan2's conventions for zeros and infinities of finite cases
inline double atan2_d(double y, double x) {
  const double ay = std::fabs(y), ax = std::fabs(x);
  const bool swap = ay > ax;
  const double num = swap ? ax : ay, den = swap ? ay : ax;
  const double t = den > 0.0 ? num / den : 0.0;
  double a = detail::atan_pos(t);  // in [0, pi/4]
  a = swap ? 1.57079632679489661923 - a : a;
  a = (x < 0.0 || (x == 0.0 && std::signbit(x))) ? 3.14159265358979323846 - a : a;
  return std::signbit(y) ? -a : a;
}
inline float atan2_f(float y, float x) { return static_cast<float>(atan2_d(y, x)); }

// acos(x) for x in [-1, 1] (NaN outside, as std::acos)
inline double acos_d(double x) {
  const double s = std::sqrt(clamp_min((1.0 - x) * (1.0 + x), 0.0));
  const double r = atan2_d(s, x);
  return (x >= -1.0 && x <= 1.0) ? r : NAN;
}
inline float acos_f(float x) { return static_cast<float>(acos_d(x)); }

// ------------------------------------------------------------------------------------------ exp, log
namespace detail {
inline double bits_to_double(int64_t i) {
  double d;
  std::memcpy(&d, &i, sizeof d);
  return d;
}
inline int64_t double_to_bits(double d) {
  int64_t i;
  std::memcpy(&i, &d, sizeof i);
  return i;
}
}  // namespace detail

// exp(x): 2^k e^r, |r| <= ln2/2, a degree-13 Taylor polynomial (relative error < 2e-16); 0 below
// -745, inf above 709.78, NaN for NaN
inline double exp_d(double x) {
  const double xc = clamp(x, -745.0, 709.78);
  const double k = round_even(xc * 1.44269504088896338700e+00);
  const double r = (xc - k * 6.93147180369123816490e-01) - k * 1.90821492927058770002e-10;
  double p = 1.0 / 6227020800.0;
  p = p * r + 1.0 / 479001600.0;
  p = p * r + 1.0 / 39916800.0;
  p = p * r + 1.0 / 3628800.0;
  p = p * r + 1.0 / 362880.0;
  p = p * r + 1.0 / 40320.0;
  p = p * r + 1.0 / 5040.0;
  p = p * r + 1.0 / 720.0;
  p = p * r + 1.0 / 120.0;
  p = p * r + 1.0 / 24.0;
  p = p * r + 1.0 / 6.0;
  p = p * r + 0.5;
  p = p * r + 1.0;
  p = p * r + 1.0;
  // 2^k in two halves so that k down to -1075 stays representable
  const int64_t ki = static_cast<int64_t>(k);
  const int64_t k1 = ki / 2, k2 = ki - k1;
  const double s1 = detail::bits_to_double((k1 + 1023) << 52), s2 = detail::bits_to_double((k2 + 1023) << 52);
  double out = p * s1 * s2;
  out = x < -745.0 ? 0.0 : out;
  out = x > 709.78 ? INFINITY : out;
  return x == x ? out : x;
}

// log(x) for x > 0: x = m 2^e, m in [sqrt(1/2), sqrt(2)), log m = 2 atanh(s) by its series
// (relative error < 1e-16); -inf at 0, NaN below 0, inf at inf; subnormals scaled first
inline double log_d(double x) {
  const bool sub = x < 2.2250738585072014e-308;
  const double xs = sub ? x * 18014398509481984.0 : x;  // 2^54
  const int64_t bits = detail::double_to_bits(xs);
  int64_t e = ((bits >> 52) & 0x7ff) - 1023;
  double m = detail::bits_to_double((bits & 0x000fffffffffffffLL) | 0x3ff0000000000000LL);
  const bool big = m > 1.41421356237309504880;
  m = big ? m * 0.5 : m;
  e = big ? e + 1 : e;
  e = sub ? e - 54 : e;
  const double s = (m - 1.0) / (m + 1.0);
  const double z = s * s;
  double p = 1.0 / 25.0;
  p = p * z + 1.0 / 23.0;
  p = p * z + 1.0 / 21.0;
  p = p * z + 1.0 / 19.0;
  p = p * z + 1.0 / 17.0;
  p = p * z + 1.0 / 15.0;
  p = p * z + 1.0 / 13.0;
  p = p * z + 1.0 / 11.0;
  p = p * z + 1.0 / 9.0;
  p = p * z + 1.0 / 7.0;
  p = p * z + 1.0 / 5.0;
  p = p * z + 1.0 / 3.0;
  p = p * z + 1.0;
  const double ed = static_cast<double>(e);
  double out = (ed * 6.93147180369123816490e-01 + 2.0 * s * p) + ed * 1.90821492927058770002e-10;
  out = x == 0.0 ? -INFINITY : out;
  out = x < 0.0 ? NAN : out;
  out = x == INFINITY ? INFINITY : out;
  return x == x ? out : x;
}

// ------------------------------------------------------------------------------------------ bits
inline int32_t float_bits(float f) {
  int32_t i;
  std::memcpy(&i, &f, sizeof i);
  return i;
}
inline float bits_float(int32_t i) {
  float f;
  std::memcpy(&f, &i, sizeof f);
  return f;
}

}  // namespace trt
