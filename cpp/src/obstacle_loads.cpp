// obstacle_loads (obstacle_loads.hpp), compiled once (the CPU's flags: no contraction) for both backends.
#include "sphcore/obstacle_loads.hpp"

#include "sphcore/effects.hpp"
#include "sphcore/grid.hpp"
#include "sphcore/moving_obstacles.hpp"

namespace sphcore {
namespace {

template <unsigned Effects, class Real>
void add_loads(const SimParams<Real>& p, const BoundaryParticles<Real>& boundary, const ObstacleView<Real>& set,
               const FluidSnapshot<Real>& fluid, std::vector<double>& loads) {
    // a pair's force on the fluid particle (m / rho_i times its force density) in the frame it was
    // summed in, turned by `turn` (none for the static ones), and the boundary particle's place
    const auto add = [&](int obstacle, const Real (&df)[3], double scale, const double (&at)[3]) {
        if (obstacle < 0) return;  // the walls' particles (wall_boundary = "particles")
        const double f[3] = {-scale * double(df[0]), -scale * double(df[1]), -scale * double(df[2])};
        double* out = &loads[6 * std::size_t(obstacle)];
        for (int a = 0; a < 3; ++a) out[a] += f[a];
        out[3] += at[1] * f[2] - at[2] * f[1];
        out[4] += at[2] * f[0] - at[0] * f[2];
        out[5] += at[0] * f[1] - at[1] * f[0];
    };
    for (std::size_t i = 0; i < fluid.n; ++i) {
        const Vec3<Real> x{fluid.x[i], fluid.y[i], fluid.z[i]}, v{fluid.vx[i], fluid.vy[i], fluid.vz[i]};
        const Real inv_rho = fluid.inv_rho[i], push = fluid.pressure[i] > Real(0) ? fluid.pressure[i] : Real(0);
        const double scale = double(p.mass) * double(inv_rho);
        int cx, cy, cz;
        cell_of(x.x, x.y, x.z, p, cx, cy, cz);
        for_each_neighbour_row(cx, cy, cz, p, boundary.cells.view(), [&](unsigned begin, unsigned end, int) {
            for (unsigned j = begin; j < end; ++j) {
                Real df[3] = {0, 0, 0};
                accumulate_boundary_force<Effects>(df[0], df[1], df[2], x.x - boundary.x[j], x.y - boundary.y[j],
                                                   x.z - boundary.z[j], v.x, v.y, v.z, boundary.psi_over_m[j], push,
                                                   inv_rho, p);
                const double at[3] = {double(boundary.x[j]), double(boundary.y[j]), double(boundary.z[j])};
                add(boundary.obstacle[j], df, scale, at);
            }
        });
        Vec3<Real> local{0, 0, 0}, v_local{0, 0, 0};
        int body = -1;
        for_each_moving_neighbour(
            set, x,
            [&](int k, Vec3<Real> l) {
                body = k;
                local = l;
                const BodyFrame<Real>& f = set.frames[k];
                const Vec3<Real> r = rotate(f.to_local, v);
                v_local = {r.x - f.velocity_local.x, r.y - f.velocity_local.y, r.z - f.velocity_local.z};
            },
            [&](const BoundaryPoint<Real>& b) {
                const BodyFrame<Real>& f = set.frames[body];
                const Vec3<Real> spin = cross(f.omega_local, Vec3<Real>{b.x - f.pivot.x, b.y - f.pivot.y, b.z - f.pivot.z});
                Real d[3] = {0, 0, 0};
                accumulate_boundary_force<Effects>(d[0], d[1], d[2], local.x - b.x, local.y - b.y, local.z - b.z,
                                                   v_local.x - spin.x, v_local.y - spin.y, v_local.z - spin.z,
                                                   b.psi_over_m, push, inv_rho, p);
                const Vec3<Real> w = rotate(f.to_world, Vec3<Real>{d[0], d[1], d[2]});
                const Real df[3] = {w.x, w.y, w.z};
                const double rest[3] = {double(b.x), double(b.y), double(b.z)};
                double at[3];
                from_rest(set.motions[body], set.poses[2 * body], rest, at);
                add(set.moving_obstacle[body], df, scale, at);
            });
    }
}

}  // namespace

template <class Real>
std::vector<double> obstacle_loads(unsigned effects, std::size_t obstacles, const SimParams<Real>& p, const BoundaryParticles<Real>& boundary,
                                   const ObstacleView<Real>& set, const FluidSnapshot<Real>& fluid) {
    std::vector<double> loads(6 * obstacles, 0.0);
    if (obstacles == 0) return loads;
    with_effects<kViscosity | kMonaghanPressure>(effects, [&](auto mask) {
        add_loads<decltype(mask)::value>(p, boundary, set, fluid, loads);
    });
    return loads;
}

template std::vector<double> obstacle_loads<float>(unsigned, std::size_t, const SimParams<float>&, const BoundaryParticles<float>&,
                                                   const ObstacleView<float>&, const FluidSnapshot<float>&);
template std::vector<double> obstacle_loads<double>(unsigned, std::size_t, const SimParams<double>&,
                                                    const BoundaryParticles<double>&, const ObstacleView<double>&,
                                                    const FluidSnapshot<double>&);

}  // namespace sphcore
