// The fluid's passes of a step (their kernels and launches: fluid_kernels.cuh, compiled by
// fluid_float.cu and fluid_double.cu), in the thread layouts of pair_walk.cuh:
//   density (Mueller et al. 2003, eq. 3) and pressure (the equation of state of stages.hpp) of
//     each sorted particle, over neighbour rows pruned to the columns that can hold neighbours; it
//     records which candidates lie within h (neighbour_masks.hpp) for the step's later pair kernels;
//   with surface tension or foam, the surface normals (Akinci et al. 2013; effects.hpp);
//   forces, integration and walls: the result scattered back to particle-id order, each particle
//     binned for the next step's sort (finish_particle), the step's largest speed and acceleration
//     for the next adaptive dt (reduce_step_maxima); or, for a pressure solver that integrates
//     itself (DFSPH), v* and XSPH's u (StepView's sw, su) instead.
// The physics: cpp/include/sphcore/stages.hpp and effects.hpp, shared with the CPU backend. Each
// kernel is a template on the effects it reads, picked from the scene's mask as the step is
// captured (with_effects, effects.hpp) by the launchers below.
#pragma once

#include <cstddef>

#include "device.cuh"
#include "sort.cuh"
#include "sphcore/boundary.hpp"
#include "sphcore/obstacle_set.hpp"
#include "sphcore/stages.hpp"
#include "step.cuh"

namespace sphcore::gpu {

// The fluid's device memory: the state in id order, and the sorted copies and per-particle
// quantities in cell order (StepView says which is which).
template <class Real>
struct FluidMemory {
    DeviceBuffer<Real3<Real>> x, v;    // state, particle-id order
    DeviceBuffer<Real4<Real>> sx, sv;  // cell order; sv.w holds 1 / rho
    DeviceBuffer<Real4<Real>> sn;      // cell order: surface normals (a normal pass only)
    DeviceBuffer<Real> rho, prs;       // cell order
    void resize(std::size_t n, bool normals) {
        x.allocate(n);
        v.allocate(n);
        sx.allocate(n);
        sv.allocate(n);
        sn.allocate(normals ? n : 0);
        rho.allocate(n);
        prs.allocate(n);
    }
    std::size_t bytes() const {
        return x.bytes() + v.bytes() + sx.bytes() + sv.bytes() + sn.bytes() + rho.bytes() + prs.bytes();
    }
};

// The obstacles' boundary particles (Akinci et al. 2012; boundary.hpp), sorted by column: x, y, z,
// Psi_b / m, and their column starts (with the tile table where the grid is tiled: grid.hpp).
// Empty without obstacles.
template <class Real>
struct BoundaryMemory {
    DeviceBuffer<Real4<Real>> x;
    DeviceBuffer<unsigned> cell_start;
    DeviceBuffer<TileEntry> tiles;  // empty: dense
    void upload(const BoundaryParticles<Real>& b);
    CellStarts starts() const {
        return {cell_start.get(), tiles.size() ? tiles.get() : nullptr, tiles.size() ? unsigned(tiles.size() - 1) : 0u};
    }
    std::size_t bytes() const { return x.bytes() + cell_start.bytes() + tiles.bytes(); }
};

// The obstacles' geometry (obstacle_set.hpp) on the device; upload returns the view the kernels'
// SimParams carry.
template <class Real>
struct ObstacleMemory {
    DeviceBuffer<ObstacleGeometry<Real>> shapes;
    DeviceBuffer<MeshTriangle> triangles;
    DeviceBuffer<unsigned> bin_start, bin_triangles, lookup_start, lookup_ids, moving_start;
    DeviceBuffer<int> moving_obstacle;
    DeviceBuffer<Motion> motions;
    DeviceBuffer<double> motion_path;
    DeviceBuffer<BodyPose> poses;
    DeviceBuffer<BodyFrame<Real>> frames;
    DeviceBuffer<MovingGrid<Real>> grids;
    DeviceBuffer<BoundaryPoint<Real>> moving_points;
    ObstacleView<Real> upload(const ObstacleSet<Real>& set);
    std::size_t bytes() const {
        return shapes.bytes() + triangles.bytes() + bin_start.bytes() + bin_triangles.bytes() + lookup_start.bytes() +
               lookup_ids.bytes() + moving_start.bytes() + moving_obstacle.bytes() + motions.bytes() +
               motion_path.bytes() + poses.bytes() + frames.bytes() + grids.bytes() + moving_points.bytes();
    }
};

// Bytes of the neighbour masks of n particles in the step's layout (wide: kSumLanes threads a
// particle; ParticleThreads::kMaskWords).
std::size_t neighbour_mask_bytes(std::size_t n, bool wide);

// The launches, in the step's layout and effects. enqueue_density: with start, it also starts the
// step on the device clock (start_step, fluid.cu); at load it computes the densities of the state.
template <class Real>
void enqueue_density(const StepView<Real>& s, bool start);
// The moving obstacles' pose pass (moving_obstacles.hpp), before a step's sort (none without them).
template <class Real>
void enqueue_moving_obstacle_poses(const StepView<Real>& s);
template <class Real>
void enqueue_normals(const StepView<Real>& s);
template <class Real>
void enqueue_forces(const StepView<Real>& s);

namespace {

// atomicMax for non-negative floating values: their bit patterns order like unsigned integers.
__device__ inline void atomic_max_nonnegative(float* a, float v) { atomicMax(reinterpret_cast<unsigned*>(a), __float_as_uint(v)); }
__device__ inline void atomic_max_nonnegative(double* a, double v) {
    atomicMax(reinterpret_cast<unsigned long long*>(a), static_cast<unsigned long long>(__double_as_longlong(v)));
}


// Block maximum of v2 and a2 (warp shuffles, then shared memory) into the clock, one atomic per block.
template <class Real>
__device__ void reduce_step_maxima(Real v2, Real a2, DeviceClock<Real>* clock) {
    for (int o = 16; o > 0; o >>= 1) {
        v2 = max(v2, __shfl_down_sync(0xffffffffu, v2, o));
        a2 = max(a2, __shfl_down_sync(0xffffffffu, a2, o));
    }
    __shared__ Real warp_v2[kBlock / 32], warp_a2[kBlock / 32];
    if ((threadIdx.x & 31) == 0) { warp_v2[threadIdx.x / 32] = v2; warp_a2[threadIdx.x / 32] = a2; }
    __syncthreads();
    if (threadIdx.x == 0) {
        for (int w = 1; w < kBlock / 32; ++w) { v2 = max(v2, warp_v2[w]); a2 = max(a2, warp_a2[w]); }
        atomic_max_nonnegative(&clock->v2max, v2);
        atomic_max_nonnegative(&clock->a2max, a2);
    }
}

// The end of particle s's step: the new state into id order, binned for the next step's sort, and
// the non-finite check (pressure: prs_s).
template <class Real>
__device__ void finish_particle(unsigned s, Vec3<Real> xn, Vec3<Real> vn, Real prs_s, const unsigned* sorted_ids,
                                Real3<Real>* x, Real3<Real>* v, NextBins next, const DeviceClock<Real>* clock,
                                unsigned long long* first_bad, const SimParams<Real>& p) {
    const GridKey key = sort_key(xn.x, xn.y, xn.z, p);
    // first: the stores and the check below overlap its round trip (a tiled grid has no counts)
    const unsigned rank = next.keys ? 0u : take_rank(unsigned(key), next);
    const unsigned id = sorted_ids[s];
    x[id] = {xn.x, xn.y, xn.z};
    v[id] = {vn.x, vn.y, vn.z};
    const int bad = nonfinite_quantity(prs_s, vn, xn);
    if (bad >= 0) atomicMin(&first_bad[bad], (clock->steps << 32) | id);  // earliest step, then lowest id
    if (next.keys) next.keys[id] = key;
    else record_bin(id, unsigned(key), rank, next);
}

}  // namespace
}  // namespace sphcore::gpu
