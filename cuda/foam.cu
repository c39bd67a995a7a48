// The foam stage (foam.cuh): foam's kernels (foam.hpp's terms, Ihmsen et al. 2012), its memory and
// its pass.
#include <algorithm>
#include <stdexcept>
#include <string>
#include <vector>

#include "foam.cuh"
#include "pair_walk.cuh"
#include "sort.cuh"
#include "sphcore/solver.hpp"

namespace sphcore::gpu {
namespace {

// The sorted fluid as foam.hpp's advection reads it; sv.w holds 1 / rho, ignored here.
template <class Real>
struct DeviceFluid {
    const Real4<Real>* __restrict__ x;
    const Real4<Real>* __restrict__ v;
    SPH_HD Vec3<Real> position(unsigned j) const { const Real4<Real> a = x[j]; return {a.x, a.y, a.z}; }
    SPH_HD Vec3<Real> velocity(unsigned j) const { const Real4<Real> a = v[j]; return {a.x, a.y, a.z}; }
};

template <class Real>
SPH_HD inline Vec3<Real> xyz(const Real4<Real>& a) { return {a.x, a.y, a.z}; }

// Per sorted fluid particle: its outward unit normal (foam.hpp) from the surface normal.
template <class Real>
__global__ void outward_normals(const Real4<Real>* __restrict__ sn, Real4<Real>* __restrict__ un, unsigned n,
                                FoamParams<Real> f) {
    wait_for_previous_kernel();
    const unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n) return;
    const Vec3<Real> u = outward_unit_normal(xyz(sn[i]), f);
    un[i] = {u.x, u.y, u.z, Real(0)};
}

template <class Real>
__device__ inline DiffuseParticle<Real> unpack(const DiffuseSlot<Real>& s) {
    return {{s.x.x, s.x.y, s.x.z}, s.x.w, {s.v.x, s.v.y, s.v.z}, s.v.w};
}
template <class Real>
__device__ inline DiffuseSlot<Real> pack(const DiffuseParticle<Real>& d) {
    return {{d.x.x, d.x.y, d.x.z, d.lifetime}, {d.v.x, d.v.y, d.v.z, d.kind}};
}

// Per sorted fluid particle (one thread, all its partials): its potentials and emission count,
// both by particle id. un: the outward unit normals.
template <class Real>
__global__ void foam_potentials_kernel(const Real4<Real>* __restrict__ sx, const Real4<Real>* __restrict__ sv,
                                       const Real4<Real>* __restrict__ un, CellStarts cell_start,
                                       const unsigned* __restrict__ sorted_ids, FoamPotentials<Real>* __restrict__ potentials,
                                       unsigned* __restrict__ counts, const DeviceClock<Real>* __restrict__ clock,
                                       unsigned n, SimParams<Real> p, FoamParams<Real> f) {
    wait_for_previous_kernel();
    const ParticleThreads<1> t;
    if (t.particle >= n) return;
    const unsigned i = t.particle;
    const Real4<Real> xi = sx[i], vi = sv[i];
    const Vec3<Real> ni = xyz(un[i]);
    Real trapped[kSumLanes] = {}, crest[kSumLanes] = {}, count[kSumLanes] = {};
    t.for_each_pruned_neighbour(xi.x, xi.y, xi.z, p, cell_start, [&](unsigned j, unsigned k) {
        const Real4<Real> xj = sx[j], vj = sv[j];
        accumulate_foam_pair(trapped[k], crest[k], count[k], xi.x - xj.x, xi.y - xj.y, xi.z - xj.z, vi.x - vj.x,
                             vi.y - vj.y, vi.z - vj.z, ni, xyz(un[j]), p, f);
    });
    const unsigned id = sorted_ids[i];
    const FoamPotentials<Real> u = foam_potentials(t.fold(trapped), t.fold(crest), t.fold(count), xyz(vi), ni, p);
    potentials[id] = u;
    counts[id] = emission_count(u, clock->step_dt, clock->steps, id, f);
}

// Per diffuse slot d < alive: the particle moved into `moved`, and whether it lives on.
template <class Real>
__global__ void advect_diffuse_kernel(const DiffuseSlot<Real>* __restrict__ diffuse, DiffuseSlot<Real>* __restrict__ moved,
                                      unsigned* __restrict__ keep, DeviceFluid<Real> fluid,
                                      CellStarts cell_start, const FoamCounters* __restrict__ counters,
                                      const DeviceClock<Real>* __restrict__ clock, unsigned capacity, SimParams<Real> p,
                                      FoamParams<Real> f) {
    wait_for_previous_kernel();
    const unsigned d = blockIdx.x * blockDim.x + threadIdx.x;
    if (d >= capacity) return;
    bool lives = false;
    if (d < counters->alive) {
        DiffuseParticle<Real> particle = unpack(diffuse[d]);
        lives = advect_diffuse(particle, clock->step_dt, fluid, cell_start, p, f);
        moved[d] = pack(particle);
    }
    keep[d] = lives ? 1u : 0u;
}

// The survivors into `diffuse`, in order (keep_at: the exclusive scan of keep).
template <class Real>
__global__ void compact_diffuse(const DiffuseSlot<Real>* __restrict__ moved, const unsigned* __restrict__ keep,
                                const unsigned* __restrict__ keep_at, DiffuseSlot<Real>* __restrict__ diffuse,
                                unsigned capacity) {
    wait_for_previous_kernel();
    const unsigned d = blockIdx.x * blockDim.x + threadIdx.x;
    if (d < capacity && keep[d]) diffuse[keep_at[d]] = moved[d];
}

// Per sorted fluid particle: its new diffuse particles after the survivors, at its place in id
// order (emit_at: the exclusive scan of counts), as far as the capacity goes; the particle of the
// last id also sets the new count and totals.
template <class Real>
__global__ void emit_diffuse_kernel(DeviceFluid<Real> fluid, const unsigned* __restrict__ sorted_ids,
                                    const FoamPotentials<Real>* __restrict__ potentials,
                                    const unsigned* __restrict__ counts, const unsigned* __restrict__ emit_at,
                                    const unsigned* __restrict__ keep, const unsigned* __restrict__ keep_at,
                                    DiffuseSlot<Real>* __restrict__ diffuse, FoamCounters* __restrict__ counters,
                                    const DeviceClock<Real>* __restrict__ clock, unsigned n, unsigned capacity,
                                    FoamParams<Real> f) {
    wait_for_previous_kernel();
    const unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n) return;
    const unsigned id = sorted_ids[i];
    const unsigned kept = keep_at[capacity - 1] + keep[capacity - 1];
    const unsigned count = counts[id];
    const unsigned long long first = 1ull * kept + emit_at[id];
    for (unsigned k = 0; k < count && first + k < capacity; ++k)
        diffuse[first + k] = pack(emit_diffuse(fluid.position(i), fluid.velocity(i), potentials[id].neighbours,
                                               clock->step_dt, clock->steps, id, k, f));
    if (id != n - 1) return;
    const unsigned long long wanted = first + count;
    const unsigned long long placed_total = wanted < capacity ? wanted : capacity;
    counters->alive = unsigned(placed_total);
    counters->emitted += placed_total - kept;
    counters->dropped += wanted - placed_total;
}
}  // namespace

template <class Real>
Foam<Real>::Foam(const FoamParams<Real>& fp) : fp_(fp) {
    for (DeviceBuffer<DiffuseSlot<Real>>* b : {&diffuse_, &diffuse_moved_}) b->allocate(fp_.capacity);
    for (DeviceBuffer<unsigned>* b : {&keep_, &keep_at_}) b->allocate(fp_.capacity);
    counters_.allocate(1);
    CUDA_CHECK(cudaMemset(counters_.get(), 0, sizeof(FoamCounters)));
}

template <class Real>
void Foam<Real>::resize(std::size_t n, cudaStream_t stream) {
    potentials_.allocate(n);
    un_.allocate(n);
    CUDA_CHECK(cudaMemset(potentials_.get(), 0, n * sizeof(FoamPotentials<Real>)));
    counts_.allocate(n);
    emit_at_.allocate(n);
    std::size_t bytes_n = 0, bytes_capacity = 0;
    exclusive_sum(nullptr, bytes_n, counts_.get(), emit_at_.get(), int(n), stream);
    exclusive_sum(nullptr, bytes_capacity, keep_.get(), keep_at_.get(), int(fp_.capacity), stream);
    scan_temp_.allocate(std::max(bytes_n, bytes_capacity));
}

template <class Real>
std::size_t Foam<Real>::bytes() const {
    return diffuse_.bytes() + diffuse_moved_.bytes() + keep_.bytes() + keep_at_.bytes() + counts_.bytes() +
           emit_at_.bytes() + potentials_.bytes() + un_.bytes() + scan_temp_.bytes();
}

// Foam's pass (foam.hpp) on the step's start state: potentials and counts, the diffuse particles
// moved and compacted, the new ones appended (the scans give each its slot).
template <class Real>
void Foam<Real>::enqueue(const StepView<Real>& s) {
    const unsigned n = s.n, capacity = fp_.capacity;
    const cudaStream_t stream = s.stream;
    const bool programmatic = s.programmatic;
    const SimParams<Real>& p = *s.p;
    const DeviceFluid<Real> fluid{s.sx, s.sv};
    launch(stream, programmatic, outward_normals<Real>, blocks_for(n), s.sn, un_.get(), n, fp_);
    launch(stream, programmatic, foam_potentials_kernel<Real>, blocks_for(n), s.sx, s.sv, un_.get(), s.cell_start,
           s.sorted_ids, potentials_.get(), counts_.get(), s.clock, n, p, fp_);
    launch(stream, programmatic, advect_diffuse_kernel<Real>, blocks_for(capacity), diffuse_.get(), diffuse_moved_.get(),
           keep_.get(), fluid, s.cell_start, counters_.get(), s.clock, capacity, p, fp_);
    std::size_t bytes = scan_temp_.size();
    exclusive_sum(scan_temp_.get(), bytes, counts_.get(), emit_at_.get(), int(n), stream);
    bytes = scan_temp_.size();
    exclusive_sum(scan_temp_.get(), bytes, keep_.get(), keep_at_.get(), int(capacity), stream);
    launch(stream, programmatic, compact_diffuse<Real>, blocks_for(capacity), diffuse_moved_.get(), keep_.get(),
           keep_at_.get(), diffuse_.get(), capacity);
    launch(stream, programmatic, emit_diffuse_kernel<Real>, blocks_for(n), fluid, s.sorted_ids, potentials_.get(),
           counts_.get(), emit_at_.get(), keep_.get(), keep_at_.get(), diffuse_.get(), counters_.get(), s.clock, n,
           capacity, fp_);
}

template <class Real>
FoamCounters Foam<Real>::read_counters() const {
    FoamCounters c{};
    CUDA_CHECK(cudaMemcpy(&c, counters_.get(), sizeof(c), cudaMemcpyDeviceToHost));
    return c;
}

template <class Real>
void Foam<Real>::read_diffuse(void* dst) const {
    const std::size_t m = n_diffuse();
    static_assert(sizeof(DiffuseSlot<Real>) == Solver::kDiffuseValues * sizeof(Real), "diffuse slots are packed");
    if (m) CUDA_CHECK(cudaMemcpy(dst, diffuse_.get(), m * sizeof(DiffuseSlot<Real>), cudaMemcpyDeviceToHost));
}

template <class Real>
void Foam<Real>::set_diffuse(const void* src, std::size_t m) {
    if (m > fp_.capacity)
        throw std::invalid_argument("foam: " + std::to_string(m) + " diffuse particles given, the capacity is " +
                                    std::to_string(fp_.capacity));
    if (m) CUDA_CHECK(cudaMemcpy(diffuse_.get(), src, m * sizeof(DiffuseSlot<Real>), cudaMemcpyHostToDevice));
    FoamCounters c = read_counters();
    c.alive = unsigned(m);
    CUDA_CHECK(cudaMemcpy(counters_.get(), &c, sizeof(c), cudaMemcpyHostToDevice));
}

template <class Real>
void Foam<Real>::read_potentials(void* dst, std::size_t n) const {
    std::vector<FoamPotentials<Real>> u(n);
    CUDA_CHECK(cudaMemcpy(u.data(), potentials_.get(), n * sizeof(FoamPotentials<Real>), cudaMemcpyDeviceToHost));
    Real* out = static_cast<Real*>(dst);
    for (const FoamPotentials<Real>& e : u) {
        *out++ = e.trapped_air; *out++ = e.wave_crest; *out++ = e.kinetic_energy; *out++ = Real(e.neighbours);
    }
}

template <class Real>
std::pair<std::uint64_t, std::uint64_t> Foam<Real>::counts() const {
    const FoamCounters c = read_counters();
    return {c.emitted, c.dropped};
}

template class Foam<float>;
template class Foam<double>;

}  // namespace sphcore::gpu
