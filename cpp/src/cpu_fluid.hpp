// The CPU backend's fluid as its passes see it: the state (particle-id order), this step's sorted
// copy (cell order: grid.hpp's stable sort by column), and the iteration every neighbour pass shares.
// A pass takes a cell's particles kLanes at a time and vectorises across them (OpenMP SIMD), visiting
// neighbours j one by one and summing them in grid.hpp's kSumLanes partial sums (by row): every
// particle's sum runs in the same order as the CUDA backend's, so the two agree bit for bit.
// The host solver (cpu_solver.cpp) and the pressure solvers (cpu_pressure_solver.hpp) share it.
#pragma once

#include <Eigen/Core>
#include <omp.h>

#include <algorithm>
#include <cstdint>
#include <vector>

#include "sphcore/boundary.hpp"
#include "sphcore/grid.hpp"
#include "sphcore/obstacle_set.hpp"
#include "sphcore/stages.hpp"

namespace sphcore {

template <class Real>
struct CpuFluid {
    using Column = Eigen::Array<Real, Eigen::Dynamic, 1>;
    // particles of one cell processed together: one 256-bit register of Real
    static constexpr int kLanes = 32 / sizeof(Real);
    // s[q][k], partial q of lane k's sum, combined in grid.hpp's order: the sums end in s[0]
    using Partials = Real[kSumLanes][kLanes];
    // largest squared speed and acceleration seen by one thread, padded to its own cache line
    struct alignas(64) Maxima {
        Real v2 = 0, a2 = 0;
    };
    static constexpr std::uint32_t kNone = 0xffffffffu;

    explicit CpuFluid(const SceneConfig& scene)
        : p(make_params<Real>(scene)), effects(scene.effects) {
        const GridShape g = make_grid_shape(scene);
        cells = CellList(g, grid_is_tiled(g));
        if (has(effects, kObstacles)) {
            boundary = make_boundary<Real>(scene, p);
            obstacles = make_obstacle_set<Real>(scene, boundary.psi_over_m_given);
            p.obstacles = obstacles.host_view();
        }
    }
    CpuFluid(const CpuFluid&) = delete;  // p.obstacles points into obstacles
    CpuFluid& operator=(const CpuFluid&) = delete;

    std::size_t size() const { return order.size(); }

    // Calls block(cx, cy, cz, first, last) for each run of at most kLanes particles of a cell, in
    // parallel over the occupied cells.
    template <class Block>
    void for_each_lane_block(Block&& block) const {
        cells.for_each_occupied_cell(p, [&](int cx, int cy, int cz, unsigned s, unsigned e) {
            for (unsigned first = s; first < e; first += kLanes)
                block(cx, cy, cz, first, std::min(e, first + kLanes) - 1);
        });
    }

    // The boundary particles' rows around cell (cx, cy, cz): none without obstacles.
    template <unsigned Effects>
    NeighbourRows boundary_rows_of(int cx, int cy, int cz) const {
        if constexpr (has(Effects, kObstacles)) return neighbour_rows(cx, cy, cz, p, boundary.cells.view());
        return NeighbourRows{};
    }

    // Partial q of a vector sum (its three components' lanes) kept for the fold.
    static void store_partial3(unsigned q, const Real (&x)[kLanes], const Real (&y)[kLanes], const Real (&z)[kLanes],
                               Partials& px, Partials& py, Partials& pz) {
        std::copy(x, x + kLanes, px[q]);
        std::copy(y, y + kLanes, py[q]);
        std::copy(z, z + kLanes, pz[q]);
    }

    static void fold_partials(Partials& s) {
        for_each_fold([&](unsigned o) {
            for (unsigned q = 0; q < o; ++q)
#pragma omp simd
                for (int k = 0; k < kLanes; ++k) s[q][k] = s[q][k] + s[q + o][k];
        });
    }

    // Positions of the sorted particles first..last, one lane each (lanes past `last` repeat it).
    void load_positions(unsigned first, unsigned last, Real (&xi)[kLanes], Real (&yi)[kLanes], Real (&zi)[kLanes]) const {
        for (int k = 0; k < kLanes; ++k) {
            const unsigned i = std::min(first + unsigned(k), last);
            xi[k] = sx[i]; yi[k] = sy[i]; zi[k] = sz[i];
        }
    }

    // The end of sorted particle s's step: its new state into id order, its speed and acceleration
    // into the thread's maxima, and the non-finite check.
    void finish_particle(std::size_t s, Vec3<Real> xn, Vec3<Real> vn, Vec3<Real> a, Maxima& maxima) {
        maxima.a2 = std::max(maxima.a2, norm2(a.x, a.y, a.z));
        maxima.v2 = std::max(maxima.v2, norm2(vn.x, vn.y, vn.z));
        const std::uint32_t id = order[s];
        const int bad = nonfinite_quantity(prs[Eigen::Index(s)], vn, xn);
        if (bad >= 0) {
#pragma omp critical(sphcore_nonfinite)
            first_bad[bad] = std::min(first_bad[bad], id);
        }
        x[id] = xn.x; y[id] = xn.y; z[id] = xn.z;
        vx[id] = vn.x; vy[id] = vn.y; vz[id] = vn.z;
    }

    Maxima& thread_maxima() { return thread_max[std::size_t(omp_get_thread_num())]; }
    void clear_maxima() { std::fill(thread_max.begin(), thread_max.end(), Maxima{}); }
    // The step's largest squared speed and acceleration, from the threads' (they set the next
    // adaptive step).
    void reduce_maxima() {
        v2max = a2max = 0;
        for (const Maxima& m : thread_max) {
            v2max = std::max(v2max, m.v2);
            a2max = std::max(a2max, m.a2);
        }
    }

    SimParams<Real> p;
    unsigned effects;  // the scene's mask (effects.hpp)
    Real dt = 0;       // this step's
    Real v2max = 0, a2max = 0;
    Column x, y, z, vx, vy, vz;                           // state, particle-id order
    Column sx, sy, sz, svx, svy, svz, rho, inv_rho, prs;  // cell order, this step
    Column snx, sny, snz;  // surface normals (cell order), with surface tension or foam (else empty)
    // With a solver whose force pass predicts (pressure_solver.hpp; cell order, else empty): the
    // velocity without pressure v* = v + dt a, and XSPH's correction u for the solver's drift
    Column pvx, pvy, pvz, pux, puy, puz;
    std::vector<std::uint32_t> order;  // cell-order slot -> particle id
    CellList cells;  // the grid's column starts (cell_list.hpp), this step's
    BoundaryParticles<Real> boundary;  // the obstacles' (empty without them)
    ObstacleSet<Real> obstacles;       // their geometry, which p.obstacles views (empty without them)
    std::vector<Maxima> thread_max = std::vector<Maxima>(std::size_t(omp_get_max_threads()));
    // the first particle (lowest id) of this step gone non-finite, by quantity (kNonFiniteQuantities)
    std::uint32_t first_bad[3] = {kNone, kNone, kNone};
};

}  // namespace sphcore
