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

template <class Real>
SPH_HD inline Real sph_sqrt(Real v) { return sqrt(v); }

}  // namespace sphcore
