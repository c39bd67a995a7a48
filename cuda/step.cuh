// The step as its passes see it: the launch settings every pass takes, and pointers to the device
// arrays of every stage (the host solver's FluidMemory, ParticleSort, BoundaryMemory, the pressure
// solver's), which the host solver puts together each time it enqueues a step. The passes of each
// stage (fluid.cuh, foam.cuh, a pressure solver's .cu) read what they need from it.
#pragma once

#include "device.cuh"
#include "sort.cuh"
#include "sphcore/params.hpp"

namespace sphcore::gpu {

template <class Real>
struct StepView {
    // the launches: their stream, whether they may start early (launch's programmatic: not where
    // the pressure solver's passes need plain dependencies, CudaPressureSolver::programmatic_launch)
    cudaStream_t stream;
    bool programmatic;
    // the scene: particles, the thread layout of the pair kernels (wide: kSumLanes threads a
    // particle, else 1; warp: the density and force kernels a warp a particle), the effects mask
    // (effects.hpp), adaptive steps, the parameters
    unsigned n;
    bool wide, warp;
    unsigned effects;
    bool adaptive;
    const SimParams<Real>* p;
    // the fluid: the state in id order (x, v); cell order: positions, velocities (w: 1 / rho),
    // surface normals (with a normal pass), densities and pressures
    Real3<Real>* x;
    Real3<Real>* v;
    Real4<Real>* sx;
    Real4<Real>* sv;
    Real4<Real>* sn;
    Real* rho;
    Real* prs;
    // the sort: the id at each place of cell order and each id's place (warp layout), the grid's
    // column starts, the neighbour masks (the density pass's), where the step's end bins the
    // particles for the next sort
    const unsigned* sorted_ids;
    const unsigned* sorted_of;
    CellStarts cell_start;
    unsigned* masks;
    NextBins next;
    // the obstacles' boundary particles (x, y, z, Psi_b / m) and their column starts (null without)
    const Real4<Real>* bx;
    CellStarts boundary_start;
    // the clock, and by quantity the first (step << 32 | id) gone non-finite
    DeviceClock<Real>* clock;
    unsigned long long* first_bad;
    // where the force pass leaves v* (the velocity after the non-pressure forces) and XSPH's u for
    // a pressure solver that integrates (cell order; CudaPressureSolver::predicted)
    Real4<Real>* sw;
    Real4<Real>* su;
};

}  // namespace sphcore::gpu
