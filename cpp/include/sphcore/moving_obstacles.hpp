// Obstacles on prescribed paths (effects.hpp: kMeshesOrMotion; their motion: motion.hpp). Each
// step's pose pass (pose_pass below: once a step, on the device for CUDA, before the density)
// evaluates every moving body's pose at the step's start and end; the pair terms then see the
// body as at the start, and the keep-out (effects.hpp) tests a particle's path against the body's
// motion over the step, in the body's frame.
//
// The pair terms find a fluid particle's neighbours among a moving body's boundary particles in
// the body's own frame, where those do not move: the particle's position goes into the frame
// (BodyFrame: x_local = R^T x + c - R^T (c + d)), is looked up on the body's grid of its boundary
// particles at rest (MovingGrid), and distances are the same in both frames. The terms are
// Akinci et al.'s (2012; effects.hpp) with the boundary particle's velocity in the viscous one:
//   v_b = omega x (x_b - (c + d)) + d',   in the body's frame R^T (v_i - v_b) = (R^T v_i - R^T d') - omega_local x (b - c)
// summed per body in its frame and turned back by R. They come after the fold of the fluid's and
// the static boundary's partial sums, in body order, then the body's cells (z, y, x) and its
// particles in the grid's order, on both backends alike.
#pragma once

#include "effects.hpp"
#include "params.hpp"

namespace sphcore {

template <class Real>
SPH_HD inline Vec3<Real> rotate(const Real (&m)[3][3], Vec3<Real> v) {
    return {dot3(m[0][0], m[0][1], m[0][2], v.x, v.y, v.z), dot3(m[1][0], m[1][1], m[1][2], v.x, v.y, v.z),
            dot3(m[2][0], m[2][1], m[2][2], v.x, v.y, v.z)};
}

template <class Real>
SPH_HD inline Vec3<Real> cross(Vec3<Real> a, Vec3<Real> b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

// The frame (params.hpp: BodyFrame) of a body of motion m at pose, from double.
template <class Real>
SPH_HD inline BodyFrame<Real> body_frame(const Motion& m, const BodyPose& pose) {
    BodyFrame<Real> f;
    const double* c = m.pivot;
    const double moved[3] = {c[0] + pose.translation[0], c[1] + pose.translation[1], c[2] + pose.translation[2]};
    double offset[3], velocity[3], omega[3];
    for (int i = 0; i < 3; ++i) {
        offset[i] = c[i];
        velocity[i] = omega[i] = 0.0;
        for (int j = 0; j < 3; ++j) {
            f.to_world[i][j] = Real(pose.rotation[i][j]);
            f.to_local[i][j] = Real(pose.rotation[j][i]);
            offset[i] -= pose.rotation[j][i] * moved[j];
            velocity[i] += pose.rotation[j][i] * pose.velocity[j];
            omega[i] += pose.rotation[j][i] * pose.omega[j];
        }
    }
    f.offset = {Real(offset[0]), Real(offset[1]), Real(offset[2])};
    f.pivot = {Real(c[0]), Real(c[1]), Real(c[2])};
    f.velocity_local = {Real(velocity[0]), Real(velocity[1]), Real(velocity[2])};
    f.omega_local = {Real(omega[0]), Real(omega[1]), Real(omega[2])};
    return f;
}

// The pose pass for moving body k over the step [t_start, t_end]: both poses, and the start's frame.
template <class Real>
SPH_HD inline void pose_pass(const ObstacleView<Real>& set, int k, double t_start, double t_end) {
    const Motion& m = set.motions[k];
    set.poses[2 * k] = body_pose(m, set.motion_path, t_start);
    set.poses[2 * k + 1] = body_pose(m, set.motion_path, t_end);
    set.frames[k] = body_frame<Real>(m, set.poses[2 * k]);
}

template <class Real>
SPH_HD inline Vec3<Real> to_body(const BodyFrame<Real>& f, Vec3<Real> x) {
    const Vec3<Real> r = rotate(f.to_local, x);
    return {r.x + f.offset.x, r.y + f.offset.y, r.z + f.offset.z};
}

// Calls body(k, local) for each moving body k with boundary particles that may lie within h of x
// (local: x in k's frame at the step's start), and point(b) for each of them.
#if defined(__CUDACC__)
#pragma nv_exec_check_disable
#endif
template <class Real, class Body, class Point>
SPH_HD inline void for_each_moving_neighbour(const ObstacleView<Real>& set, Vec3<Real> x, Body&& body, Point&& point) {
    for (int k = 0; k < set.moving_count; ++k) {
        const Vec3<Real> local = to_body(set.frames[k], x);
        const MovingGrid<Real>& g = set.grids[k];
        const Real u[3] = {(local.x - g.origin.x) * g.inv_cell, (local.y - g.origin.y) * g.inv_cell,
                           (local.z - g.origin.z) * g.inv_cell};
        int lo[3], hi[3];
        bool near = true;
        for (int a = 0; a < 3; ++a) {
            // more than a cell off the grid: no boundary particle within h (cells are wider than h)
            if (!(u[a] >= Real(-1)) || !(u[a] < Real(g.cells[a] + 1))) near = false;
            const int c = near ? (u[a] < Real(0) ? -1 : int(u[a])) : 0;
            lo[a] = c > 0 ? c - 1 : 0;
            hi[a] = c + 1 < g.cells[a] ? c + 1 : g.cells[a] - 1;
        }
        if (!near) continue;
        body(k, local);
        for (int cz = lo[2]; cz <= hi[2]; ++cz)
            for (int cy = lo[1]; cy <= hi[1]; ++cy) {
                const unsigned row = g.first_cell + unsigned((cz * g.cells[1] + cy) * g.cells[0]);
                const unsigned begin = set.moving_start[row + unsigned(lo[0])], end = set.moving_start[row + unsigned(hi[0]) + 1];
                for (unsigned j = begin; j < end; ++j) point(set.moving_points[g.first_point + j]);
            }
    }
}

// The moving bodies' share of a density pass's weight sum (effects.hpp: accumulate_boundary_density).
template <class Real>
SPH_HD inline Real add_moving_density(Real w_sum, Vec3<Real> x, const SimParams<Real>& p) {
    Vec3<Real> local{0, 0, 0};
    for_each_moving_neighbour(
        p.obstacles, x, [&](int, Vec3<Real> l) { local = l; },
        [&](const BoundaryPoint<Real>& b) {
            accumulate_boundary_density(w_sum, norm2(local.x - b.x, local.y - b.y, local.z - b.z), b.psi_over_m, p);
        });
    return w_sum;
}

// The moving bodies' share of the force density on a particle at x with velocity v (effects.hpp:
// accumulate_boundary_force, with the relative velocity), in the scene's frame.
template <unsigned Effects, class Real>
SPH_HD inline Vec3<Real> moving_force(Vec3<Real> x, Vec3<Real> v, Real pressure_i, Real inv_rho_i,
                                      const SimParams<Real>& p) {
    const ObstacleView<Real>& set = p.obstacles;
    const Real push = pressure_i > Real(0) ? pressure_i : Real(0);
    Vec3<Real> total{0, 0, 0}, local{0, 0, 0}, v_local{0, 0, 0}, sum{0, 0, 0};
    int body = -1;
    const auto finish = [&]() {  // the body's sum, turned into the scene's frame
        if (body < 0) return;
        const Vec3<Real> f = rotate(set.frames[body].to_world, sum);
        total = {total.x + f.x, total.y + f.y, total.z + f.z};
    };
    for_each_moving_neighbour(
        set, x,
        [&](int k, Vec3<Real> l) {
            finish();
            body = k;
            local = l;
            const BodyFrame<Real>& f = set.frames[k];
            const Vec3<Real> r = rotate(f.to_local, v);
            v_local = {r.x - f.velocity_local.x, r.y - f.velocity_local.y, r.z - f.velocity_local.z};
            sum = {0, 0, 0};
        },
        [&](const BoundaryPoint<Real>& b) {
            const BodyFrame<Real>& f = set.frames[body];
            const Vec3<Real> spin = cross(f.omega_local, Vec3<Real>{b.x - f.pivot.x, b.y - f.pivot.y, b.z - f.pivot.z});
            accumulate_boundary_force<Effects>(sum.x, sum.y, sum.z, local.x - b.x, local.y - b.y, local.z - b.z,
                                               v_local.x - spin.x, v_local.y - spin.y, v_local.z - spin.z, b.psi_over_m,
                                               push, inv_rho_i, p);
        });
    finish();
    return total;
}

// --- keeping out: static obstacles through the lookup grid, moving ones in their frames ---------

// The lookup cell (params.hpp: ObstacleView) of x, clamped to the grid.
template <class Real>
SPH_HD inline unsigned obstacle_lookup_cell(const ObstacleView<Real>& set, Vec3<Real> x) {
    const double xs[3] = {double(x.x), double(x.y), double(x.z)};
    int c[3];
    for (int k = 0; k < 3; ++k) {
        const double u = (xs[k] - set.lookup_origin[k]) * set.lookup_inv_cell;
        c[k] = !(u >= 0.0) ? 0 : (u >= double(set.lookup_cells[k]) ? set.lookup_cells[k] - 1 : int(u));
    }
    return unsigned((c[2] * set.lookup_cells[1] + c[1]) * set.lookup_cells[0] + c[0]);
}

// Where the scene point x is in a body at rest when the body has pose P (motion m): c + R^T (x - c - d).
SPH_HD inline void to_rest(const Motion& m, const BodyPose& P, const double (&x)[3], double (&rest)[3]) {
    double r[3];
    for (int k = 0; k < 3; ++k) r[k] = x[k] - m.pivot[k] - P.translation[k];
    for (int i = 0; i < 3; ++i)
        rest[i] = m.pivot[i] + ((P.rotation[0][i] * r[0] + P.rotation[1][i] * r[1]) + P.rotation[2][i] * r[2]);
}

// The inverse: c + d + R (rest - c).
SPH_HD inline void from_rest(const Motion& m, const BodyPose& P, const double (&rest)[3], double (&x)[3]) {
    double r[3];
    for (int k = 0; k < 3; ++k) r[k] = rest[k] - m.pivot[k];
    for (int i = 0; i < 3; ++i)
        x[i] = m.pivot[i] + P.translation[i] + ((P.rotation[i][0] * r[0] + P.rotation[i][1] * r[1]) + P.rotation[i][2] * r[2]);
}

// The velocity of the body point at scene point x: omega x (x - c - d) + d'.
SPH_HD inline void body_velocity(const Motion& m, const BodyPose& P, const double (&x)[3], double (&v)[3]) {
    double r[3];
    for (int k = 0; k < 3; ++k) r[k] = x[k] - m.pivot[k] - P.translation[k];
    v[0] = (P.omega[1] * r[2] - P.omega[2] * r[1]) + P.velocity[0];
    v[1] = (P.omega[2] * r[0] - P.omega[0] * r[2]) + P.velocity[1];
    v[2] = (P.omega[0] * r[1] - P.omega[1] * r[0]) + P.velocity[2];
}

// A moving obstacle against a particle that moved from x_start to x over the step: in the body's
// frame (at rest), the path runs from where x_start was at the step's start pose to where x is at
// its end pose, so the body's own motion over the step is part of the path (a paddle sweeping
// over a particle meets it). The static tests then act in that frame (keep_out_of, mesh_stop) on
// the velocity relative to the body's surface there, which the damping acts on; the result goes
// back through the end pose. A particle whose path ends farther than kObstacleReach h from the
// body's bounds is not tested.
template <class Real>
SPH_HD inline void keep_out_of_moving(const ObstacleGeometry<Real>& o, Vec3<Real> x_start, Vec3<Real>& x, Vec3<Real>& v,
                                      const SimParams<Real>& p) {
    const ObstacleView<Real>& set = p.obstacles;
    const Motion& m = set.motions[o.moving];
    const BodyPose& start = set.poses[2 * o.moving];
    const BodyPose& end = set.poses[2 * o.moving + 1];
    const double xw0[3] = {double(x_start.x), double(x_start.y), double(x_start.z)};
    const double xw1[3] = {double(x.x), double(x.y), double(x.z)};
    double a0[3], a1[3];
    to_rest(m, start, xw0, a0);
    to_rest(m, end, xw1, a1);
    const double reach = kObstacleReach * double(p.kernel.h);
    const double lo[3] = {double(o.a.x), double(o.a.y), double(o.a.z)}, hi[3] = {double(o.b.x), double(o.b.y), double(o.b.z)};
    for (int k = 0; k < 3; ++k)
        if (!(a1[k] > lo[k] - reach && a1[k] < hi[k] + reach)) return;
    double wall[3];
    body_velocity(m, end, xw1, wall);
    // the velocity relative to the body's surface, in its frame: R^T (v - v_wall)
    const double rel[3] = {double(v.x) - wall[0], double(v.y) - wall[1], double(v.z) - wall[2]};
    Vec3<Real> rel_local{};
    Real* rl[3] = {&rel_local.x, &rel_local.y, &rel_local.z};
    for (int i = 0; i < 3; ++i) *rl[i] = Real((end.rotation[0][i] * rel[0] + end.rotation[1][i] * rel[1]) + end.rotation[2][i] * rel[2]);
    double moved[3];
    if (o.kind == kObstacleMesh) {
        double n[3];
        if (!mesh_stop(o, set, a0, a1, moved, n)) return;
        damp_into(rel_local, n, p);
    } else {
        Vec3<Real> xl{Real(a1[0]), Real(a1[1]), Real(a1[2])};
        const Vec3<Real> before = xl;
        keep_out_of(o, xl, rel_local, p);
        if (xl.x == before.x && xl.y == before.y && xl.z == before.z) return;  // not inside
        moved[0] = double(xl.x);
        moved[1] = double(xl.y);
        moved[2] = double(xl.z);
    }
    double xw[3];
    from_rest(m, end, moved, xw);
    x = {Real(xw[0]), Real(xw[1]), Real(xw[2])};
    // back in the scene's frame: the surface's velocity where the particle now is, plus R rel
    body_velocity(m, end, xw, wall);
    const double r[3] = {double(rel_local.x), double(rel_local.y), double(rel_local.z)};
    Real* vs[3] = {&v.x, &v.y, &v.z};
    for (int i = 0; i < 3; ++i)
        *vs[i] = Real(wall[i] + ((end.rotation[i][0] * r[0] + end.rotation[i][1] * r[1]) + end.rotation[i][2] * r[2]));
}

// The obstacles act on a particle that moved from x_start to x: the static ones listed where it
// ended, in increasing index, then the moving ones. MeshesOrMotion (effects.hpp: kMeshesOrMotion,
// a scene with a mesh or a moving obstacle): without it, every obstacle is a box or a sphere at
// rest, and only their tests are compiled.
template <bool MeshesOrMotion, class Real>
SPH_HD inline void keep_out_of_obstacles(Vec3<Real> x_start, Vec3<Real>& x, Vec3<Real>& v, const SimParams<Real>& p) {
    const ObstacleView<Real>& set = p.obstacles;
    if (set.count == 0) return;
    const unsigned c = obstacle_lookup_cell(set, x);
    for (unsigned k = set.lookup_start[c]; k < set.lookup_start[c + 1]; ++k) {
        const ObstacleGeometry<Real>& o = set.shapes[set.lookup_ids[k]];
        if constexpr (MeshesOrMotion) {
            if (o.kind == kObstacleMesh) {
                keep_out_of_mesh(o, x_start, x, v, p);
                continue;
            }
        }
        keep_out_of(o, x, v, p);
    }
    if constexpr (MeshesOrMotion)
        for (int k = 0; k < set.moving_count; ++k) keep_out_of_moving(set.shapes[set.moving_obstacle[k]], x_start, x, v, p);
}

}  // namespace sphcore
