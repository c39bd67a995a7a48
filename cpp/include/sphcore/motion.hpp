// Prescribed motion of a rigid body as a function of time: one source for the CPU and the CUDA
// backend (SPH_HD, double precision, no library trigonometry), so both evaluate the same pose to
// the bit at every step.
//
// A body point whose position at rest (in the scene file) is x0 is at
//     x(t) = c + R(t) (x0 - c) + d(t),     v(t) = omega(t) x R(t) (x0 - c) + d'(t)
// with c the motion's pivot (the point the body turns about, at rest), R the rotation, d the
// translation, omega the angular velocity (omega x r = R' R^T r) and d' the velocity of the
// moving pivot c + d. Angles in a Motion are in degrees (as the scene's), omega in rad/s.
//
// The kinds (python/sphcore/motion.py parses the scene's [obstacle.motion] table into these and
// documents the fields for users):
// - sinusoid: d = A ramp(s) sin(360 s / T + phase) axis, s = t - start;
// - rotation: about `axis` through `pivot` by the angle
//       theta = A ramp(s) sin(360 s / T + phase) + rate travel(s)       [degrees]
//   (an oscillation where period > 0, a constant rate where rate != 0; the scene gives one);
// - path: keyframes (t, position, angles) in a shared table; position and the angles (degrees
//   about x, then y, then z: R = Rz Ry Rx, as python/sphcore/geometry.py's rotation_matrix) are
//   interpolated linearly between keyframes, so the velocity and the Euler angles' rates are
//   constant on each segment and omega is the exact angular velocity of that R(t) (below);
// - lift: d = speed travel(s) axis, s = t - start, held at `distance` once it gets there (when
//   distance > 0).
// Before its start (s < 0) a sinusoid, rotation or lift rests at its pose at s = 0; a path rests
// at its first keyframe before the first time and at its last after the last time.
//
// The ramp (ramp > 0) raises the amplitude (or the rate, or the lift's speed) over `ramp`
// seconds by half a cosine, ramp(s) = (1 - cos(pi s / ramp)) / 2, which starts and ends with zero
// slope: the motion and its velocity are continuous (C1) and start from rest. travel(s) is the
// integral of ramp from 0 to s: s / 2 - ramp / (2 pi) sin(pi s / ramp) within the ramp,
// s - ramp / 2 after it; without a ramp, ramp = 1 and travel(s) = s.
#pragma once

#include "config.hpp"

namespace sphcore {

// The kinds of Motion::kind (the scene's motion.kind values, in python/sphcore/motion.py).
constexpr int kMotionNone = 0;  // at rest: R = I, d = 0
constexpr int kMotionSinusoid = 1;
constexpr int kMotionRotation = 2;
constexpr int kMotionPath = 3;
constexpr int kMotionLift = 4;

// One row of a path's keyframe table: time [s], position (the translation d) [m], angles about
// x, y, z [degrees]. A path's rows are path_rows consecutive rows from path_first of a table all
// bodies share, times strictly increasing.
constexpr int kPathColumns = 7;

struct Motion {
    int kind = kMotionNone;
    double axis[3] = {0, 0, 0};   // unit: sinusoid's and lift's direction, rotation's axis
    double pivot[3] = {0, 0, 0};  // c [m]: rotation's point on the axis; path's centre of its angles
    double amplitude = 0;         // sinusoid [m], rotation [degrees]
    double period = 0;            // [s]; rotation: 0 for a constant rate
    double phase = 0;             // [degrees]
    double rate = 0;              // rotation at a constant rate [degrees/s]
    double start = 0;             // [s]
    double ramp = 0;              // [s]; 0: none
    double speed = 0;             // lift [m/s]
    double distance = 0;          // lift [m]; 0: it does not stop
    int path_first = 0;           // path: its first row in the keyframe table
    int path_rows = 0;            // path: its rows (at least 2)
};

struct BodyPose {
    double rotation[3][3];  // R, rotation[i][j] = R_ij
    double translation[3];  // d [m]
    double velocity[3];     // d' [m/s]: the velocity of the moving pivot c + d
    double omega[3];        // angular velocity [rad/s]
};

// ---------------------------------------------------------------------------------------------
// Trigonometry in degrees, the same to the bit on the host and the device (the CUDA math library
// and glibc may round sin and cos differently). Only +, -, *, exact rint and fma; the backends'
// flags (no contraction) keep each operation as written.

constexpr double kMotionPi = 3.14159265358979323846;
// pi / 180 as hi + lo: hi the double nearest to it, lo the double nearest to the rest.
constexpr double kRadPerDegHi = 0x1.1df46a2529d39p-6;
constexpr double kRadPerDegLo = 0x1.5c1d8becdd291p-62;

SPH_HD inline double motion_rint(double v) {
#if defined(__CUDA_ARCH__)
    return rint(v);
#else
    return std::rint(v);
#endif
}

// sin and cos of x + y radians for |x| <= pi/4 (a little beyond is as accurate), y a tail of
// about an ulp of x. Taylor series to x^19 and x^20: the first term left out is below 1e-19 of
// the value at pi/4, and the coefficients 1/n! (n <= 20: n! is exact in double) are rounded
// once, at compile time. cos adds back the rounding error of w = 1 - x^2/2, which
// (1 - w) - x^2/2 gives exactly (both subtractions are exact by Sterbenz's lemma: w lies in
// [1/2, 1], and 1 - w within a rounding of x^2/2); the tail enters to first order:
// sin(x + y) = sin x + y cos x, cos(x + y) = cos x - y sin x.
SPH_HD inline void sin_cos_kernel(double x, double y, double& s, double& c) {
    constexpr double s3 = -1.0 / 6.0, s5 = 1.0 / 120.0, s7 = -1.0 / 5040.0, s9 = 1.0 / 362880.0,
                     s11 = -1.0 / 39916800.0, s13 = 1.0 / 6227020800.0, s15 = -1.0 / 1307674368000.0,
                     s17 = 1.0 / 355687428096000.0, s19 = -1.0 / 121645100408832000.0;
    constexpr double c4 = 1.0 / 24.0, c6 = -1.0 / 720.0, c8 = 1.0 / 40320.0, c10 = -1.0 / 3628800.0,
                     c12 = 1.0 / 479001600.0, c14 = -1.0 / 87178291200.0, c16 = 1.0 / 20922789888000.0,
                     c18 = -1.0 / 6402373705728000.0, c20 = 1.0 / 2432902008176640000.0;
    const double z = x * x;
    const double ps = s3 + z * (s5 + z * (s7 + z * (s9 + z * (s11 + z * (s13 + z * (s15 + z * (s17 + z * s19)))))));
    const double pc = c4 + z * (c6 + z * (c8 + z * (c10 + z * (c12 + z * (c14 + z * (c16 + z * (c18 + z * c20)))))));
    const double hz = 0.5 * z;
    const double w = 1.0 - hz;
    c = w + (((1.0 - w) - hz) + (z * z * pc - x * y));
    s = x + (x * z * ps + y * w);
}

// sin and cos of `degrees`, to about an ulp, for |degrees| < 2^52. The reduction is exact:
// degrees = 90 q + f with q an integer and |f| <= 45, and f = degrees - 90 q is exact because
// both terms are multiples of ulp(degrees) (ulp <= 1) and |f| is smaller than |degrees|. f is
// turned into radians as hi + lo (an exact product by fma plus the constant's tail), so the
// only rounding before the series is that of the sum hi + lo.
SPH_HD inline void sin_cos_deg(double degrees, double& s, double& c) {
    const double q = motion_rint(degrees / 90.0);
    const double f = degrees - 90.0 * q;
    const double hi = f * kRadPerDegHi;
    const double lo = sph_fma(f, kRadPerDegHi, -hi) + f * kRadPerDegLo;
    double ks, kc;
    sin_cos_kernel(hi, lo, ks, kc);
    switch (static_cast<int>(static_cast<long long>(q) & 3)) {  // the quadrant, q mod 4 (also for q < 0)
        case 0: s = ks; c = kc; break;
        case 1: s = kc; c = -ks; break;
        case 2: s = -ks; c = -kc; break;
        default: s = -kc; c = ks; break;
    }
}

// ---------------------------------------------------------------------------------------------
// The ramp (file comment): its value r, its slope dr/ds [1/s] and its travel (integral) [s], s >= 0.
struct RampState {
    double value, slope, travel;
};

SPH_HD inline RampState ramp_at(double s, double ramp) {
    if (!(ramp > 0.0)) return {1.0, 0.0, s};
    if (s >= ramp) return {1.0, 0.0, s - 0.5 * ramp};
    double sn, cs;
    sin_cos_deg(180.0 * (s / ramp), sn, cs);
    return {0.5 - 0.5 * cs, (kMotionPi / (2.0 * ramp)) * sn, 0.5 * s - (ramp / (2.0 * kMotionPi)) * sn};
}

// A ramped oscillation A ramp(s) sin(360 s / T + phase) (value) and its time derivative (rate),
// s >= 0.
struct Oscillation {
    double value, rate;
};

SPH_HD inline Oscillation oscillation_at(double s, double amplitude, double period, double phase, const RampState& r) {
    double sn, cs;
    sin_cos_deg(360.0 * (s / period) + phase, sn, cs);
    const double angular_frequency = 2.0 * kMotionPi / period;  // [rad/s]
    return {amplitude * (r.value * sn), amplitude * (r.slope * sn + r.value * (angular_frequency * cs))};
}

SPH_HD inline void pose_at_rest(BodyPose& p) {
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) p.rotation[i][j] = i == j ? 1.0 : 0.0;
        p.translation[i] = p.velocity[i] = p.omega[i] = 0.0;
    }
}

// R = cos(theta) I + sin(theta) [k]x + (1 - cos(theta)) k k^T: the rotation by theta degrees about
// the unit axis k, right-handed (Rodrigues).
SPH_HD inline void axis_rotation(const double k[3], double theta_degrees, double (&r)[3][3]) {
    double sn, cs;
    sin_cos_deg(theta_degrees, sn, cs);
    const double vers = 1.0 - cs;
    r[0][0] = cs + vers * (k[0] * k[0]);
    r[0][1] = vers * (k[0] * k[1]) - sn * k[2];
    r[0][2] = vers * (k[0] * k[2]) + sn * k[1];
    r[1][0] = vers * (k[1] * k[0]) + sn * k[2];
    r[1][1] = cs + vers * (k[1] * k[1]);
    r[1][2] = vers * (k[1] * k[2]) - sn * k[0];
    r[2][0] = vers * (k[2] * k[0]) - sn * k[1];
    r[2][1] = vers * (k[2] * k[1]) + sn * k[0];
    r[2][2] = cs + vers * (k[2] * k[2]);
}

// A path's pose at time t (clamped to its first and last keyframes, at rest outside them).
// R = Rz(az) Ry(ay) Rx(ax) of the interpolated angles; with the angles' rates constant on the
// segment, R' R^T = [omega]x with
//     omega = az' e_z + ay' Rz e_y + ax' Rz Ry e_x
// (each factor's rate about its own axis, carried out by the factors to its left), in rad/s.
SPH_HD inline void path_pose(const Motion& m, const double* table, double t, BodyPose& p) {
    const double* first = table + kPathColumns * m.path_first;
    const int n = m.path_rows;
    const double* a;  // the row the pose starts from
    const double* b;  // the segment's end (a again where at rest)
    double f = 0.0, inv_dt = 0.0;
    if (!(t >= first[0])) {
        a = b = first;
    } else if (t >= first[kPathColumns * (n - 1)]) {
        a = b = first + kPathColumns * (n - 1);
    } else {  // first[lo] <= t < first[hi]: the segment by bisection
        int lo = 0, hi = n - 1;
        while (hi - lo > 1) {
            const int mid = lo + (hi - lo) / 2;
            if (first[kPathColumns * mid] <= t) lo = mid; else hi = mid;
        }
        a = first + kPathColumns * lo;
        b = first + kPathColumns * hi;
        const double dt = b[0] - a[0];
        f = (t - a[0]) / dt;
        inv_dt = 1.0 / dt;
    }
    double sn[3], cs[3], rate[3];
    for (int i = 0; i < 3; ++i) {
        const double dx = b[1 + i] - a[1 + i], da = b[4 + i] - a[4 + i];
        p.translation[i] = a[1 + i] + f * dx;
        p.velocity[i] = dx * inv_dt;
        sin_cos_deg(a[4 + i] + f * da, sn[i], cs[i]);
        rate[i] = (da * inv_dt) * kRadPerDegHi;
    }
    const double cx = cs[0], sx = sn[0], cy = cs[1], sy = sn[1], cz = cs[2], sz = sn[2];
    p.rotation[0][0] = cz * cy;
    p.rotation[0][1] = (cz * sy) * sx - sz * cx;
    p.rotation[0][2] = (cz * sy) * cx + sz * sx;
    p.rotation[1][0] = sz * cy;
    p.rotation[1][1] = (sz * sy) * sx + cz * cx;
    p.rotation[1][2] = (sz * sy) * cx - cz * sx;
    p.rotation[2][0] = -sy;
    p.rotation[2][1] = cy * sx;
    p.rotation[2][2] = cy * cx;
    p.omega[0] = rate[0] * (cz * cy) - rate[1] * sz;
    p.omega[1] = rate[0] * (sz * cy) + rate[1] * cz;
    p.omega[2] = rate[2] - rate[0] * sy;
}

// The pose and its rates at time t [s] of a body moving by m; path_table: the keyframe table
// (rows of kPathColumns) that a path's rows index, unread by the other kinds.
SPH_HD inline BodyPose body_pose(const Motion& m, const double* path_table, double t) {
    BodyPose p;
    pose_at_rest(p);
    if (m.kind == kMotionPath) {
        path_pose(m, path_table, t, p);
        return p;
    }
    if (m.kind != kMotionSinusoid && m.kind != kMotionRotation && m.kind != kMotionLift) return p;
    const double s = t - m.start;
    const bool moving = s >= 0.0;  // before the start: the pose at s = 0, at rest
    const RampState r = ramp_at(moving ? s : 0.0, m.ramp);
    if (m.kind == kMotionSinusoid) {
        const Oscillation o = oscillation_at(moving ? s : 0.0, m.amplitude, m.period, m.phase, r);
        for (int i = 0; i < 3; ++i) {
            p.translation[i] = o.value * m.axis[i];
            p.velocity[i] = moving ? o.rate * m.axis[i] : 0.0;
        }
    } else if (m.kind == kMotionRotation) {
        double theta = 0.0, theta_rate = 0.0;  // [degrees], [degrees/s]
        if (m.period > 0.0) {
            const Oscillation o = oscillation_at(moving ? s : 0.0, m.amplitude, m.period, m.phase, r);
            theta = o.value;
            theta_rate = o.rate;
        }
        if (m.rate != 0.0) {
            theta = theta + m.rate * r.travel;
            theta_rate = theta_rate + m.rate * r.value;
        }
        axis_rotation(m.axis, theta, p.rotation);
        for (int i = 0; i < 3; ++i) p.omega[i] = moving ? (theta_rate * kRadPerDegHi) * m.axis[i] : 0.0;
    } else {  // lift
        double distance = m.speed * r.travel, speed = m.speed * r.value;
        if (!moving) {
            distance = speed = 0.0;
        } else if (m.distance > 0.0 && distance >= m.distance) {
            distance = m.distance;
            speed = 0.0;
        }
        for (int i = 0; i < 3; ++i) {
            p.translation[i] = distance * m.axis[i];
            p.velocity[i] = speed * m.axis[i];
        }
    }
    return p;
}

// Where the body point at rest at x0 is under pose p of motion m, and its velocity:
// x = (c + d) + R (x0 - c), v = omega x R (x0 - c) + d'.
SPH_HD inline void body_point(const Motion& m, const BodyPose& p, const double x0[3], double x[3], double v[3]) {
    const double r0[3] = {x0[0] - m.pivot[0], x0[1] - m.pivot[1], x0[2] - m.pivot[2]};
    double r[3];
    for (int i = 0; i < 3; ++i) r[i] = (p.rotation[i][0] * r0[0] + p.rotation[i][1] * r0[1]) + p.rotation[i][2] * r0[2];
    for (int i = 0; i < 3; ++i) x[i] = (m.pivot[i] + p.translation[i]) + r[i];
    v[0] = (p.omega[1] * r[2] - p.omega[2] * r[1]) + p.velocity[0];
    v[1] = (p.omega[2] * r[0] - p.omega[0] * r[2]) + p.velocity[1];
    v[2] = (p.omega[0] * r[1] - p.omega[1] * r[0]) + p.velocity[2];
}

}  // namespace sphcore
