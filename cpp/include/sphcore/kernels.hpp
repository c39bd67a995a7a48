// Smoothing kernels of Mueller, Charypar & Gross 2003, "Particle-Based Fluid Simulation for
// Interactive Applications" (SCA 2003), eqs. (20)-(22). One function each; prefactors come
// precomputed in KernelCoeffs so the inner loops do no divisions by pi or powers of h.
#pragma once

#include "config.hpp"

namespace sphcore {

template <class Real>
struct KernelCoeffs {
    Real h;           // smoothing radius
    Real h2;          // h^2
    Real poly6;       // 315 / (64 pi h^9)
    Real spiky_grad;  // -45 / (pi h^6)  (so grad W = spiky_grad (h - r)^2 r_vec / r)
    Real visc_lap;    // 45 / (pi h^6)
    Real cohesion;    // 32 / (pi h^9)
    Real cohesion_core;  // h^6 / 64
    Real min_r2;      // below this squared distance the pair direction is undefined (coincident)
};

constexpr double kPi = 3.14159265358979323846;

// scale x 45 / (pi h^6), as (scale 45) / (pi h^6): grad W_spiky's constant (scale -1), lap
// W_viscosity's (scale 1), and the fluid pair force's, which fold the particles' constants into it
// (params.hpp, pair_pressure_scale and pair_viscous_scale).
inline double spiky_constant(double scale, double h) { return scale * 45.0 / (kPi * std::pow(h, 6)); }

template <class Real>
KernelCoeffs<Real> make_kernel_coeffs(double h) {
    KernelCoeffs<Real> k;
    k.h = Real(h);
    k.h2 = Real(h * h);
    k.poly6 = Real(315.0 / (64.0 * kPi * std::pow(h, 9)));
    k.spiky_grad = Real(spiky_constant(-1.0, h));
    k.visc_lap = Real(spiky_constant(1.0, h));
    k.cohesion = Real(32.0 / (kPi * std::pow(h, 9)));
    k.cohesion_core = Real(std::pow(h, 6) / 64.0);
    // (1e-6 h)^2: far below any physical spacing, far above the denormal range of float.
    k.min_r2 = Real(1e-12 * h * h);
    return k;
}

// A pair's gap to the support's edge, h^2 - r^2: positive inside the support (in_support).
template <class Real>
SPH_HD inline Real support_gap(Real r2, const KernelCoeffs<Real>& k) {
    return k.h2 - r2;
}

// Whether a pair at squared distance r2 lies in the kernels' support. Every kernel here, and so
// every pair term built on them (stages.hpp, effects.hpp, foam.hpp), is exactly 0 where it does not:
// a sum may skip those pairs without changing a bit.
template <class Real>
SPH_HD inline bool in_support(Real r2, const KernelCoeffs<Real>& k) {
    return support_gap(r2, k) > Real(0);
}

// W_poly6's shape (h^2 - r^2)^3 inside the support, 0 outside, from the pair's support gap: the
// gap's positive part cubed, 0 outside without a select of its own. W_poly6 without its constant,
// for sums that scale by it once (the density's: one multiplication a pair less).
template <class Real>
SPH_HD inline Real poly6_shape_of_gap(Real gap) {
    const Real d = positive_part(gap);
    return d * d * d;
}

// W_poly6(r, h) = 315/(64 pi h^9) (h^2 - r^2)^3 for r <= h, else 0.   [Mueller 2003, eq. 20]
// Takes r^2: no sum needs r itself.
template <class Real>
SPH_HD inline Real w_poly6(Real r2, const KernelCoeffs<Real>& k) {
    return k.poly6 * poly6_shape_of_gap(support_gap(r2, k));
}

// |grad W_spiky| factor: grad W_spiky(r_vec, h) = -45/(pi h^6) (h - r)^2 r_vec/r.   [eq. 21]
// Returns the scalar s with grad W = s * r_vec, i.e. -45/(pi h^6) (h-r)^2 / r, and 0 outside
// the support or for coincident points (r^2 < min_r2), where the direction is undefined and the
// pair exerts no pressure force.
template <class Real>
SPH_HD inline Real grad_spiky_over_r(Real r2, Real r, const KernelCoeffs<Real>& k) {
    const Real d = k.h - r;
    // `&`, not `&&`: no branch, so that SIMD loops over pairs vectorise
    return ((r2 < k.h2) & (r2 >= k.min_r2)) ? k.spiky_grad * d * d / r : Real(0);
}

// lap W_viscosity(r, h) = 45/(pi h^6) (h - r) for r <= h, else 0.   [eq. 22]
template <class Real>
SPH_HD inline Real lap_viscosity(Real r2, Real r, const KernelCoeffs<Real>& k) {
    return r2 < k.h2 ? k.visc_lap * (k.h - r) : Real(0);
}

// The two above without their constants, for pair terms that fold those into constants of their
// own (stages.hpp, force_term: a multiplication a pair less each): (h - r)^2 / r and h - r where
// they are not 0.
template <class Real>
SPH_HD inline Real spiky_shape_over_r(Real r2, Real r, const KernelCoeffs<Real>& k) {
    const Real d = k.h - r;
    return ((r2 < k.h2) & (r2 >= k.min_r2)) ? d * d / r : Real(0);
}
template <class Real>
SPH_HD inline Real viscosity_shape(Real r2, Real r, const KernelCoeffs<Real>& k) {
    return r2 < k.h2 ? k.h - r : Real(0);
}

// Cohesion kernel of Akinci, Akinci & Teschner 2013 ("Versatile surface tension and adhesion for
// SPH fluids", ACM TOG 32(6), eq. 2): attracting at r > h/2, repelling closer, 0 beyond h,
//   C(r) = 32/(pi h^9) (h - r)^3 r^3                  for h/2 < r <= h
//          32/(pi h^9) (2 (h - r)^3 r^3 - h^6/64)     for 0 < r <= h/2
// Divided by r, as the force along the pair's vector needs it; 0 for coincident points, whose
// direction is undefined (as grad_spiky_over_r).
template <class Real>
SPH_HD inline Real cohesion_over_r(Real r2, Real r, const KernelCoeffs<Real>& k) {
    const Real d = k.h - r;
    const Real outer = d * d * d * r2;  // (h - r)^3 r^3 / r
    const Real c = r2 > Real(0.25) * k.h2 ? outer : Real(2) * outer - k.cohesion_core / r;
    return ((r2 < k.h2) & (r2 >= k.min_r2)) ? k.cohesion * c : Real(0);
}

}  // namespace sphcore
