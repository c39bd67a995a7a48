// Host/device qualifier and a small vector type shared by the CPU and CUDA backends.
#pragma once

#if defined(__CUDACC__)
#define SPH_HD __host__ __device__
#else
#define SPH_HD
#endif

#include <cmath>

namespace sphcore {

template <class Real>
struct Vec3 {
    Real x, y, z;
};

template <class Real>
SPH_HD inline Vec3<Real> operator+(Vec3<Real> a, Vec3<Real> b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
template <class Real>
SPH_HD inline Vec3<Real> operator-(Vec3<Real> a, Vec3<Real> b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
template <class Real>
SPH_HD inline Vec3<Real> operator*(Real s, Vec3<Real> a) { return {s * a.x, s * a.y, s * a.z}; }
template <class Real>
SPH_HD inline Vec3<Real>& operator+=(Vec3<Real>& a, Vec3<Real> b) {
    a.x += b.x; a.y += b.y; a.z += b.z;
    return a;
}
template <class Real>
SPH_HD inline Real dot(Vec3<Real> a, Vec3<Real> b) { return a.x * b.x + a.y * b.y + a.z * b.z; }

// Both backends compile with floating-point contraction off (-ffp-contract=off, nvcc
// --fmad=false) and IEEE sqrt and division, so each operation rounds the same way on the CPU and
// the GPU and the two backends compute bit-identical states. Fused multiply-adds are written
// out where wanted, with sph_fma.
template <class Real>
SPH_HD inline Real sph_sqrt(Real v) { return sqrt(v); }

template <class Real>
SPH_HD inline Real sph_fma(Real a, Real b, Real c) {
#if defined(__CUDA_ARCH__)
    return fma(a, b, c);
#else
    return std::fma(a, b, c);
#endif
}

// v where v > 0, else 0 (NaN included). On the GPU one max instruction (which may return -0 for
// -0: a zero either way, and no sum here starts at -0, so none can tell them apart).
template <class Real>
SPH_HD inline Real positive_part(Real v) {
#if defined(__CUDA_ARCH__)
    return fmax(v, Real(0));
#else
    return v > Real(0) ? v : Real(0);
#endif
}

template <class Real>
SPH_HD inline bool sph_isfinite(Real v) {
#if defined(__CUDA_ARCH__)
    return isfinite(v);
#else
    return std::isfinite(v);
#endif
}

template <class Real>
SPH_HD inline Real norm2(Real dx, Real dy, Real dz) { return sph_fma(dx, dx, sph_fma(dy, dy, dz * dz)); }
template <class Real>
SPH_HD inline Real dot3(Real ax, Real ay, Real az, Real bx, Real by, Real bz) {
    return sph_fma(ax, bx, sph_fma(ay, by, az * bz));
}

}  // namespace sphcore
