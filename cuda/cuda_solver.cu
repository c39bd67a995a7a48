// CUDA backend. Per step (after the CUDA samples' `particles`, Green 2008):
//   1. a counting sort by the grid column of each particle (its key): the last step's force kernel
//      counted each column's particles (an atomic a particle, which is also its rank there); a scan
//      of the counts gives the column starts, and each particle goes to its column's start + rank
//   2. the reorder of positions and velocities into sorted order (4-vectors: one 16-byte load
//      each), each particle at its place in its column by id (small scenes in small grids: 1 and 2
//      in one kernel, from each column's list of its particles, sort_listed_columns)
//   3. density and pressure of each sorted particle, over neighbour rows pruned to the columns
//      that can hold neighbours (grid.hpp: the pruning drops only exact-zero terms)
//   (3b. with surface tension or foam, the surface normals of each sorted particle: effects.hpp)
//   4. forces, integration and walls; the result is scattered back to particle-id order, each
//      particle binned for the next step's sort (its key and rank, 1)
//   (5. with foam, its pass on the step's start state (foam.hpp): potentials and emission counts,
//      the diffuse particles moved, the survivors compacted and the new ones appended, by scans)
// In 3 and 4 each particle has kSumLanes threads, one per partial sum of grid.hpp's order, when the
// scene's threads fit on the device at once: each walks the neighbour rows of its partial (grid.hpp:
// the partials are by row) as one run, and they combine their partials with warp shuffles in that order.
// Larger scenes have one thread per particle, holding all its partials (ParticleThreads). Scenes
// whose warps fill at most 4/5 of the device run the density and force kernels a warp a particle,
// its lanes sharing the candidates (WarpParticle). The
// density kernel tests every candidate against h and records the answers (neighbour_masks.hpp);
// the normals, forces and DFSPH's kernels then run their pair terms on the neighbours alone.
// Particles of equal key are in id order, exactly as on the CPU backend (a stable sort of the id
// order): both sum each particle's neighbours in the same order.
// Steps are captured in CUDA graphs of 2^k steps and replayed; step(n) does no host round trip
// between its checks (scene.check_every steps apart), each one launch and one synchronisation.
// The renderer can take the positions without a host round trip (write_positions_to_gl_buffer:
// CUDA-OpenGL interop, a device-to-device copy into its vertex buffer).
// Physics: cpp/include/sphcore/stages.hpp, shared with the CPU backend.
#include <cuda_runtime.h>

#include <cub/block/block_scan.cuh>
#include <cub/device/device_scan.cuh>
#include <cuda/atomic>
#include <array>
#include <cstdlib>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "sphcore/boundary.hpp"
#include "sphcore/dfsph.hpp"
#include "sphcore/foam.hpp"
#include "sphcore/grid.hpp"
#include "sphcore/neighbour_masks.hpp"
#include "sphcore/solver.hpp"
#include "sphcore/stages.hpp"

// The one CUDA-OpenGL call needed (cudart's, from cuda_gl_interop.h, which would need the GL headers
// for its GLuint, an unsigned int); the mapping calls are in cuda_runtime_api.h.
extern "C" cudaError_t CUDARTAPI cudaGraphicsGLRegisterBuffer(cudaGraphicsResource** resource, unsigned int buffer,
                                                             unsigned int flags);

namespace sphcore {
namespace {

void check_cuda(cudaError_t e, const char* what) {
    if (e != cudaSuccess) {
        cudaGetLastError();  // clear a sticky-free error so later calls are not poisoned
        throw std::runtime_error(std::string("CUDA error in ") + what + ": " + cudaGetErrorName(e) + " (" +
                                 cudaGetErrorString(e) + ")");
    }
}
#define CUDA_CHECK(call) check_cuda((call), #call)

// A non-blocking stream, destroyed with its owner (also where the owner's constructor throws).
class Stream {
public:
    Stream() = default;
    ~Stream() { if (handle_) cudaStreamDestroy(handle_); }
    Stream(const Stream&) = delete;
    Stream& operator=(const Stream&) = delete;
    void create() { CUDA_CHECK(cudaStreamCreateWithFlags(&handle_, cudaStreamNonBlocking)); }
    operator cudaStream_t() const { return handle_; }

private:
    cudaStream_t handle_ = nullptr;
};

// A device buffer; allocation failure says how much was asked and how much is free.
template <class T>
class DeviceBuffer {
public:
    DeviceBuffer() = default;
    explicit DeviceBuffer(std::size_t count) { allocate(count); }
    ~DeviceBuffer() { if (ptr_) cudaFree(ptr_); }
    DeviceBuffer(const DeviceBuffer&) = delete;
    DeviceBuffer& operator=(const DeviceBuffer&) = delete;
    void allocate(std::size_t count) {
        if (ptr_) { cudaFree(ptr_); ptr_ = nullptr; }
        count_ = count;
        if (count == 0) return;
        const std::size_t bytes = count * sizeof(T);
        const cudaError_t e = cudaMalloc(&ptr_, bytes);
        if (e != cudaSuccess) {
            cudaGetLastError();
            ptr_ = nullptr;
            std::size_t free_b = 0, total_b = 0;
            cudaMemGetInfo(&free_b, &total_b);
            std::ostringstream msg;
            msg << "CUDA out of memory: asked for " << bytes << " bytes (" << double(bytes) / (1 << 20) << " MiB), "
                << double(free_b) / (1 << 20) << " MiB free of " << double(total_b) / (1 << 20) << " MiB ("
                << cudaGetErrorString(e) << ")";
            throw std::runtime_error(msg.str());
        }
    }
    T* get() const { return ptr_; }
    std::size_t size() const { return count_; }

private:
    T* ptr_ = nullptr;
    std::size_t count_ = 0;
};

// One T in pinned host memory that kernels can write (mapped; the same address on both sides).
template <class T>
class PinnedHostValue {
public:
    PinnedHostValue() = default;
    ~PinnedHostValue() { if (ptr_) cudaFreeHost(ptr_); }
    void allocate() {
        if (!ptr_) CUDA_CHECK(cudaHostAlloc(reinterpret_cast<void**>(&ptr_), sizeof(T), cudaHostAllocMapped));
        *ptr_ = T{};
    }
    PinnedHostValue(const PinnedHostValue&) = delete;
    PinnedHostValue& operator=(const PinnedHostValue&) = delete;
    T* get() const { return ptr_; }

private:
    T* ptr_ = nullptr;
};

// 3- and 4-vectors of the solver's precision; the 4-vectors are aligned for one wide load.
template <class Real>
struct Real3 {
    Real x, y, z;
};
template <class Real>
struct alignas(4 * sizeof(Real)) Real4 {
    Real x, y, z, w;
};

constexpr int kBlock = 128;
// Graphs of 1, 2, 4, ... 2^(kGraphRungs - 1) steps: a run of steps launches one graph a set bit of
// its count, so each graph launch (and the boundary between two, where the next graph's first
// kernel cannot start early) is shared by many steps of a small scene.
constexpr int kGraphRungs = 11;
inline unsigned blocks_for(std::size_t n) { return unsigned((n + kBlock - 1) / kBlock); }
static_assert(32 % kSumLanes == 0 && kBlock % 32 == 0, "a particle's sum lanes must lie in one warp");

// The clock on the device: steps taken, simulated time (adaptive mode), the last step's dt and
// limiter, and the largest squared speed and acceleration of the last force pass, which set the
// next adaptive dt.
template <class Real>
struct DeviceClock {
    unsigned long long steps;
    double time;
    double t_end;  // advance(): the time to land on; 0 when not advancing
    Real dt;
    int limiter;
    Real v2max, a2max;
    Real step_dt;  // what this step's force pass integrates with: dt, or 0 in a step past t_end
};

// atomicMax for non-negative floating values: their bit patterns order like unsigned integers.
__device__ inline void atomic_max_nonnegative(float* a, float v) { atomicMax(reinterpret_cast<unsigned*>(a), __float_as_uint(v)); }
__device__ inline void atomic_max_nonnegative(double* a, double v) {
    atomicMax(reinterpret_cast<unsigned long long*>(a), static_cast<unsigned long long>(__double_as_longlong(v)));
}

// The 32 bits of a value that hold its sign bit, in the top bit.
__device__ inline unsigned sign_word(float v) { return __float_as_uint(v); }
__device__ inline unsigned sign_word(double v) { return unsigned(__double2hiint(v)); }

// --- kernels --------------------------------------------------------------------------------

// Programmatic dependent launch (Hopper; launch_after_previous below): a kernel launched that way
// may start while the one before it drains, and waits here before it reads anything that one
// wrote. It then lets the next kernel's blocks come in, to wait at the same point: the next
// kernel is launched once every block of this one has passed here, so its early blocks take only
// the slots that this one's last blocks free as they finish, and its launch and ramp-up overlap
// this one's drain (at every size: bench/NOTES.md, log 30). Since a kernel lets the next in only
// after its own wait, what a kernel does before its wait may read what the kernels before its
// predecessor wrote. (A kernel launched plainly, as with DFSPH, has waited for its predecessor
// already, and lets in no kernel early.)
__device__ inline void wait_for_previous_kernel() {
#if defined(__CUDA_ARCH__) && __CUDA_ARCH__ >= 900
    cudaGridDependencySynchronize();
    cudaTriggerProgrammaticLaunchCompletion();
#endif
}

// The counting sort by column (grid.hpp's sort_key): particles of one column in id order, as the
// CPU's stable sort of the id order puts them.
//  - bin_particle (in the step's last kernel, or compute_keys at load): a particle's next key, and
//    its rank among its column's particles: the count of the column before its atomic increment
//    (so the ranks of a column are in no particular order);
//  - the scan of the counts (CUB): cell_start[c] = the particles in columns < c, so that empty
//    columns get the start of the next occupied one and a row of cells is one contiguous range;
//  - bin_by_column: each particle to its column's start + rank;
//  - reorder_by_column: each particle's place is its column's start + the number of its column's
//    particles of smaller id (a column holds a few: the density pass walks at least as many per
//    particle), where it is gathered; it also zeroes the counts for the next step's increments.
// (Each pair is one 8-byte uint2: one scattered store, not two (bench/NOTES.md, log 22b).)
// Small grids sort in one kernel instead (sort_listed_columns, below), from lists of each column's
// particles that bin_particle also writes.
// A column's list: its first ids by rank. A column holds ~2 particles in water at rest and up to 4
// in a lattice; with 8 slots the collapsing blocks of bench/backends.py overfilled a few a step, and
// each such column cost a search of all bins (10,648 particles: 0.032 -> 0.144 ms a step, H100).
constexpr unsigned kColumnSlots = 16;

// Where a particle's binning goes: (key, rank) by id, the columns' counts, and with the one-kernel
// sort the columns' lists (kColumnSlots ids a column; null without).
struct NextBins {
    uint2* bins;
    unsigned* counts;
    unsigned* column_ids;
};

// A particle's rank in column `key` (the atomic increment of its count), then its bin and, with the
// lists, its slot (record_bin): apart, so that the step's end can work while the atomic is away.
__device__ inline unsigned take_rank(unsigned key, const NextBins& next) { return atomicAdd(&next.counts[key], 1u); }
__device__ inline void record_bin(unsigned id, unsigned key, unsigned rank, const NextBins& next) {
    next.bins[id] = make_uint2(key, rank);
    if (next.column_ids && rank < kColumnSlots) next.column_ids[key * kColumnSlots + rank] = id;
}
__device__ inline void bin_particle(unsigned id, unsigned key, const NextBins& next) {
    record_bin(id, key, take_rank(key, next), next);
}

// The keys and ranks of the state (at load: each step's last kernel bins the next).
template <class Real>
__global__ void compute_keys(const Real3<Real>* __restrict__ x, NextBins next, unsigned n, SimParams<Real> p) {
    const unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n) return;
    const Real3<Real> xi = x[i];
    bin_particle(i, sort_key(xi.x, xi.y, xi.z, p), next);
}

// What the sort reads and writes. bins: (key, rank) by id (bin_particle's); binned: (key, id) at
// each particle's column start + rank; sorted_ids, sx, sv, kappa, kappa_v: cell order.
template <class Real>
struct SortBuffers {
    const uint2* bins;
    unsigned* counts;
    unsigned* cell_start;
    uint2* binned;
    unsigned* sorted_ids;
    unsigned* sorted_of;  // each id's place in cell order, for the warp layout's density kernel (else null)
    const Real3<Real>* x;
    const Real3<Real>* v;
    Real4<Real>* sx;
    Real4<Real>* sv;
    const Real* kappa_id;  // DFSPH's warm starts, by id (null without DFSPH)
    const Real* kappa_v_id;
    Real* kappa;
    Real* kappa_v;
};

template <class Real>
__device__ inline void bin_by_column(unsigned id, const SortBuffers<Real>& b) {
    const uint2 bin = b.bins[id];
    b.binned[b.cell_start[bin.x] + bin.y] = make_uint2(bin.x, id);
}

// A particle's state as the sort moves it (id order to cell order): its id, position and velocity,
// and with DFSPH the pressures its solves start warm from.
template <class Real>
struct MovedParticle {
    unsigned id;
    Real3<Real> x, v;
    Real kappa, kappa_v;
};

template <class Real>
__device__ inline MovedParticle<Real> gather_particle(unsigned id, const SortBuffers<Real>& b) {
    MovedParticle<Real> m{id, b.x[id], b.v[id], Real(0), Real(0)};
    if (b.kappa) {
        m.kappa = b.kappa_id[id];
        m.kappa_v = b.kappa_v_id[id];
    }
    return m;
}

// Into sorted place `place`: the id into sorted_ids, position and velocity as 4-vectors (one
// 16-byte store each), the pressures.
template <class Real>
__device__ inline void store_particle(unsigned place, const MovedParticle<Real>& m, const SortBuffers<Real>& b) {
    b.sorted_ids[place] = m.id;
    if (b.sorted_of) b.sorted_of[m.id] = place;
    b.sx[place] = {m.x.x, m.x.y, m.x.z, Real(0)};
    b.sv[place] = {m.v.x, m.v.y, m.v.z, Real(0)};
    if (b.kappa) {
        b.kappa[place] = m.kappa;
        b.kappa_v[place] = m.kappa_v;
    }
}

template <class Real>
__device__ inline void place_particle(unsigned place, unsigned id, const SortBuffers<Real>& b) {
    store_particle(place, gather_particle(id, b), b);
}

// The binned particle at t to its place (above).
template <class Real>
__device__ inline void reorder_by_column(unsigned t, const SortBuffers<Real>& b) {
    const uint2 binned = b.binned[t];
    const unsigned key = binned.x, id = binned.y;
    const unsigned begin = b.cell_start[key], end = b.cell_start[key + 1];
    unsigned place = begin;
    for (unsigned u = begin; u < end; ++u) place += b.binned[u].y < id ? 1u : 0u;
    if (t == begin) b.counts[key] = 0;
    place_particle(place, id, b);
}

template <class Real>
__global__ void bin_kernel(SortBuffers<Real> b, unsigned n) {
    wait_for_previous_kernel();
    const unsigned id = blockIdx.x * blockDim.x + threadIdx.x;
    if (id < n) bin_by_column(id, b);
}

template <class Real>
__global__ void reorder_kernel(SortBuffers<Real> b, unsigned n) {
    wait_for_previous_kernel();
    const unsigned t = blockIdx.x * blockDim.x + threadIdx.x;
    if (t < n) reorder_by_column(t, b);
}

// --- The sort of small grids in one kernel (bench/NOTES.md, log 28) ---
// The general sort is three dependent launches (the scan, binning, reorder) and CUB's scan two of
// them; in a small scene each is a short chain of round trips to memory plus its launch. Here a
// block of threads takes a slice of columns, a thread a column: it loads its column's list into
// shared memory while its block scans the counts, which gives each column's start within the block;
// the totals of the blocks before give the block's (each block publishes its own as soon as its
// scan has it, so the blocks wait on each other's first phase only). Meanwhile a thread a particle
// of the slice finds its column (a binary search of the block's starts) and its place there: the
// number of listed ids below its own, which is the general path's place. Each column thread writes
// its start and zeroes its count. A column of more than kColumnSlots particles (crowding) is placed
// by a warp that finds its particles among all bins, in id order. The grid must be resident at once
// (a block waits for those before it): at most kListSortBlocksMax blocks, and only where the device
// holds them all (listed_sort_fits_).
constexpr unsigned kListSortBlock = 512;
constexpr unsigned kListSortBlocksMax = 128;  // so a lane of the first warp reads at most 4 totals
constexpr std::size_t kListedEntriesMax = std::size_t(kListSortBlock) * kListSortBlocksMax;  // columns + 1

// The listed particle at place r among the particles of a block's columns, whose block-local starts
// are local_start (kListSortBlock + 1 of them, the last the block's total): its id and block-local
// place; none if its column is crowded (no list).
struct ListedParticle {
    bool listed;
    unsigned id, place;
};
__device__ inline ListedParticle listed_particle(unsigned r, const unsigned* local_start, const unsigned* block_ids) {
    unsigned lo = 0, hi = kListSortBlock;  // the last column starting at or before r: local_start[lo] <= r < local_start[hi]
    while (hi - lo > 1) {
        const unsigned mid = (lo + hi) / 2;
        if (local_start[mid] <= r) lo = mid;
        else hi = mid;
    }
    const unsigned begin = local_start[lo], count = local_start[lo + 1] - begin;
    if (count > kColumnSlots) return {false, 0, 0};
    const unsigned* ids = block_ids + lo * kColumnSlots;
    const unsigned id = ids[r - begin];
    unsigned place = begin;
#pragma unroll
    for (unsigned e = 0; e < kColumnSlots; ++e)
        if (e < count) place += ids[e] < id ? 1u : 0u;
    return {true, id, place};
}

// Each block's total of its last launch, tagged with the launch: block b's word is tag << 32 | its
// columns' particles, the tag the number of launches so far. Every block writes its word every
// launch, so between launches all words carry one tag, and a launch's is one more than the block's
// own word's: no block has to move it on at the end (log 29: that was a fence and an atomic's round
// trip on the kernel's tail).
struct ListSortSync {
    unsigned long long totals[kListSortBlocksMax];
};

template <class Real>
__global__ void __launch_bounds__(kListSortBlock) sort_listed_columns(SortBuffers<Real> b, const unsigned* __restrict__ column_ids,
                                                                      ListSortSync* sync, unsigned entries, unsigned n) {
    wait_for_previous_kernel();
    using BlockScan = cub::BlockScan<unsigned, kListSortBlock>;
    __shared__ typename BlockScan::TempStorage scan;
    __shared__ unsigned local_start[kListSortBlock + 1], block_start;
    constexpr unsigned kQuads = kColumnSlots / 4;  // a list as 16-byte loads
    __shared__ uint4 lists[kListSortBlock * kQuads];
    const unsigned first_column = blockIdx.x * kListSortBlock, c = first_column + threadIdx.x, lane = threadIdx.x % 32;
    using Word = cuda::atomic_ref<unsigned long long, cuda::thread_scope_device>;
    const unsigned long long tag =  // the first warp's: this launch's
        threadIdx.x < 32 ? (Word(sync->totals[blockIdx.x]).load(cuda::memory_order_relaxed) >> 32) + 1 : 0;
    const unsigned count = c < entries ? b.counts[c] : 0u;
    const bool listed = count <= kColumnSlots;
    uint4 list[kQuads] = {};
#pragma unroll
    for (unsigned q = 0; q < kQuads; ++q)
        if (listed && 4 * q < count) list[q] = reinterpret_cast<const uint4*>(column_ids)[std::size_t(c) * kQuads + q];
    unsigned local = 0, total = 0;
    BlockScan(scan).ExclusiveSum(count, local, total);
    local_start[threadIdx.x] = local;
#pragma unroll
    for (unsigned q = 0; q < kQuads; ++q)
        if (listed && 4 * q < count) lists[threadIdx.x * kQuads + q] = list[q];
    if (threadIdx.x == 0) local_start[kListSortBlock] = total;
    __syncthreads();
    if (threadIdx.x == 0) Word(sync->totals[blockIdx.x]).store(tag << 32 | total, cuda::memory_order_relaxed);
    // this thread's first particle, gathered while the first warp waits for the blocks before
    const unsigned* block_ids = reinterpret_cast<const unsigned*>(lists);
    ListedParticle first{false, 0, 0};
    MovedParticle<Real> moved{};
    if (threadIdx.x < total) {
        first = listed_particle(threadIdx.x, local_start, block_ids);
        if (first.listed) moved = gather_particle(first.id, b);
    }
    if (threadIdx.x < 32) {
        constexpr unsigned kReads = kListSortBlocksMax / 32;
        unsigned long long w[kReads];
#pragma unroll
        for (unsigned m = 0; m < kReads; ++m) {  // all loads first, so that they overlap
            const unsigned k = lane + 32 * m;
            w[m] = k < blockIdx.x ? Word(sync->totals[k]).load(cuda::memory_order_relaxed) : tag << 32;
        }
        unsigned before = 0;
#pragma unroll
        for (unsigned m = 0; m < kReads; ++m) {
            while ((w[m] >> 32) != tag) w[m] = Word(sync->totals[lane + 32 * m]).load(cuda::memory_order_relaxed);
            before += unsigned(w[m]);
        }
        for (unsigned o = 16; o > 0; o /= 2) before += __shfl_xor_sync(~0u, before, o);
        if (lane == 0) block_start = before;
    }
    __syncthreads();
    if (first.listed) store_particle(block_start + first.place, moved, b);
    for (unsigned r = threadIdx.x + kListSortBlock; r < total; r += kListSortBlock) {
        const ListedParticle more = listed_particle(r, local_start, block_ids);
        if (more.listed) place_particle(block_start + more.place, more.id, b);
    }
    const unsigned start = block_start + local;
    if (c < entries) {
        b.cell_start[c] = start;
        if (count > 0) b.counts[c] = 0;
    }
    for (unsigned lanes = __ballot_sync(~0u, !listed); lanes; lanes &= lanes - 1) {
        const int leader = __ffs(int(lanes)) - 1;
        const unsigned column = __shfl_sync(~0u, c, leader);
        unsigned place = __shfl_sync(~0u, start, leader);
        constexpr unsigned kLoads = 4;  // a lane's loads in flight at once
        for (unsigned base = 0; base < n; base += 32 * kLoads) {  // ids in order, kLoads warps' worth at a time
            bool in[kLoads];
#pragma unroll
            for (unsigned m = 0; m < kLoads; ++m) {
                const unsigned id = base + 32 * m + lane;
                in[m] = id < n && b.bins[id].x == column;
            }
#pragma unroll
            for (unsigned m = 0; m < kLoads; ++m) {
                const unsigned in_lanes = __ballot_sync(~0u, in[m]);
                if (in[m]) place_particle(place + unsigned(__popc(in_lanes & ((1u << lane) - 1u))), base + 32 * m + lane, b);
                place += unsigned(__popc(in_lanes));
            }
        }
    }
}

// Writes rho, p and, into sv[i].w, 1 / rho (this kernel reads only sx, so that is race-free).
// In a step (not at load) its first thread also starts the step on the device clock: counts it
// and, adaptive, sets its dt from the last force pass's maxima (the shared step_limit), shortened
// to land on clock.t_end. A step with nothing left to advance (advance() launches whole graphs)
// integrates with step_dt = 0, is not counted and leaves the clock and its maxima as they were:
// it changes nothing. The force kernel reads the clock after it: launches on one stream run in
// order, so every force thread sees this step's values.
template <class Real>
__device__ void start_step(DeviceClock<Real>* c, const SimParams<Real>& p, bool adaptive) {
    if (adaptive) {
        int limiter = kLimitMax;
        if (c->t_end > 0.0 && !(c->time < c->t_end)) {  // past the end
            c->step_dt = Real(0);
            return;
        }
        Real dt = step_limit(c->v2max, c->a2max, p.dt, p, limiter);
        const bool last = c->t_end > 0.0 && clamp_to_end(dt, limiter, c->time, c->t_end);
        c->dt = c->step_dt = dt;
        c->limiter = limiter;
        c->time = last ? c->t_end : c->time + double(dt);
        ++c->steps;
        c->v2max = c->a2max = Real(0);
    } else {
        ++c->steps;
    }
}

// A run of candidates: rows of the sorted arrays back to back, each in a fixed slot, so that the run
// sits in registers (log 12's indexed array went to local memory). Place c of the run is sorted
// index c + shift[s] of the last slot s whose first place is at most c: a slot without a row has
// first ~0u and is passed over, as is an empty row (the next row starts at its place).
template <int Slots>
struct RowRun {
    unsigned first[Slots];  // the place in the run of slot s's first candidate (~0u: no row)
    unsigned shift[Slots];  // its sorted index less that place (modulo 2^32: candidate() adds it back)
    unsigned length = 0;
    __device__ void skip_row(int s) {
        first[s] = ~0u;
        shift[s] = 0;
    }
    __device__ void add_row(int s, unsigned begin, unsigned end) {
        first[s] = length;
        shift[s] = begin - length;
        length += end - begin;
    }
    // The sorted index at place c < length; used(s) says whether slot s may hold a row (where that is
    // known when compiled, the compares of the others go).
    template <class Used>
    __device__ unsigned candidate(unsigned c, Used used) const {
        unsigned shift_c = shift[0];
#pragma unroll
        for (int s = 1; s < Slots; ++s)
            if (used(s) && c >= first[s]) shift_c = shift[s];
        return c + shift_c;
    }
    __device__ unsigned candidate(unsigned c) const {
        return candidate(c, [](int) { return true; });
    }
};

// The Threads threads of one particle (a power of two up to kSumLanes): thread g serves sorted
// particle g / Threads, and of grid.hpp's kSumLanes partial sums those q = lane + Threads k, one
// per k < kPartials, in registers; partial q sums the rows at positions q, q + kSumLanes, ... A
// particle's threads are adjacent lanes of one warp, so `mask` names them. Threads = kSumLanes
// (one partial each, and so its own rows alone) shortens each thread's chain for scenes smaller
// than the device; Threads = 1 (all partials in one thread) suits larger ones. Either way every
// sum runs in grid.hpp's order: same bits.
template <unsigned Threads>
struct ParticleThreads {
    static_assert(Threads >= 1 && Threads <= kSumLanes && (Threads & (Threads - 1)) == 0, "threads per particle");
    static constexpr unsigned kPartials = kSumLanes / Threads;
    unsigned particle, lane, mask;
    __device__ ParticleThreads() {
        const unsigned long long g = 1ull * blockIdx.x * blockDim.x + threadIdx.x;  // n Threads may pass 2^32
        particle = unsigned(g / Threads);
        lane = unsigned(g % Threads);
        const unsigned group = Threads == 32 ? 0xffffffffu : (1u << (Threads % 32)) - 1;  // no 1 << 32
        mask = group << ((threadIdx.x % 32) & ~(Threads - 1));
    }
    // Given threads: those of a particle in a warp of another layout (the warp layout's lanes < kSumLanes).
    __device__ ParticleThreads(unsigned particle_, unsigned lane_, unsigned mask_)
        : particle(particle_), lane(lane_), mask(mask_) {}
    // Each of a thread's partials q (grid.hpp) sums a few rows (2-3 of four partials): the thread
    // finds them first and walks their candidates as one run, in the sum's order, so that a warp
    // runs each partial until its longest run is done, not each row until that row's longest is
    // (NOTES, logs 18 and 19). A row's slot is its place among its partial's rows (RowRun), and the
    // set-ups come before the run, together (log 11's rows found mid-loop diverged).
    using OwnRun = RowRun<kRowsPerPartial>;
    // The run of this thread's partial k (partial lane + Threads k) around the particle at frame f.
    template <class Real>
    __device__ OwnRun own_run(const RowFrame<Real>& f, unsigned k, const SimParams<Real>& p,
                              const unsigned* cell_start) const {
        OwnRun run;
#pragma unroll
        for (int s = 0; s < kRowsPerPartial; ++s) {
            run.skip_row(s);
            const int position = partial_row(lane + Threads * k, s);
            unsigned begin, end;
            if (position >= 0 && pruned_row(f, position, p, cell_start, begin, end)) run.add_row(s, begin, end);
        }
        return run;
    }
    // fn(j, k) for the candidates j of this thread's pruned rows around (x, y, z), partial k's in
    // grid.hpp's order.
    template <class Real, class Fn>
    __device__ void for_each_pruned_neighbour(Real x, Real y, Real z, const SimParams<Real>& p,
                                              const unsigned* cell_start, Fn&& fn) const {
        const RowFrame<Real> f = row_frame(x, y, z, p);
#pragma unroll
        for (unsigned k = 0; k < kPartials; ++k) {
            const OwnRun run = own_run(f, k, p, cell_start);
            for (unsigned c = 0; c < run.length; ++c) fn(run.candidate(c), k);
        }
    }
    // Neighbour masks (neighbour_masks.hpp): a run's candidates are recorded in spans of kMaskSpan,
    // one mask word's bits at most, bit c for the span's candidate c. kMaskWords a thread: room for
    // 160 candidates a particle with one thread (at rest, a jittered block's particles have up to
    // 151: bench/neighbour_loops.py), 96 for each of kSumLanes threads (its own rows: up to 60);
    // candidates past it are evaluated unrecorded. Thread g of the n Threads has its words at
    // masks[w * n Threads + g].
    static constexpr unsigned kMaskSpan = 32;
    static constexpr unsigned kMaskWords = Threads == 1 ? 5 : 3;
    // The order of a thread's runs in its mask stream: r-th the partial stream_partial(r). With
    // several partials a thread, each k < kPartials / 2 is followed by k + kPartials / 2, the partial
    // the fold's first round adds to it, so that the pair's marks are one stretch of the stream that
    // for_each_marked_pair walks as one loop. (The order of the partials changes no sum: each keeps
    // its own rows' order.)
    static constexpr unsigned kPairs = kPartials > 1 ? kPartials / 2 : 1;
    __device__ static constexpr unsigned stream_partial(unsigned r) {
        return kPartials > 1 ? r / 2 + (r % 2) * kPairs : r;
    }
    __device__ unsigned long long mask_thread() const { return 1ull * particle * Threads + lane; }
    // The end of the span of [b, end) that starts at b.
    __device__ static unsigned span_end(unsigned b, unsigned end) { return end - b > kMaskSpan ? b + kMaskSpan : end; }
    // for_each_pruned_neighbour of a particle of the n, fn(j, k) returning j's support gap
    // (kernels.hpp): whether j lies within h recorded into masks. A candidate is marked unless its
    // gap's sign bit is set (one funnel shift a candidate, no compare): so also at a gap of +0, on
    // the support's edge, and for a NaN gap of either sign, which costs the pair kernels a term
    // that is 0 or NaN (neighbour_masks.hpp), never a bit of a finite result.
    template <class Real, class Fn>
    __device__ void record_pruned_neighbours(Real x, Real y, Real z, const SimParams<Real>& p, const unsigned* cell_start,
                                             unsigned* masks, unsigned n, Fn&& fn) const {
        NeighbourMaskWriter mask(masks + mask_thread(), 1ull * n * Threads, kMaskWords);
        const RowFrame<Real> f = row_frame(x, y, z, p);
#pragma unroll
        for (unsigned r = 0; r < kPartials; ++r) {
            const unsigned k = stream_partial(r);
            const OwnRun run = own_run(f, k, p, cell_start);
            for (unsigned s = 0; s < run.length; s += kMaskSpan) {
                const unsigned se = span_end(s, run.length);
                unsigned outside = 0;  // the gaps' sign bits, candidate s's in the top bit, as it came first
                for (unsigned c = s; c < se; ++c) outside = __funnelshift_l(sign_word(fn(run.candidate(c), k)), outside, 1);
                mask.append(__brev(~outside) >> (32 - (se - s)), se - s);
            }
        }
        mask.finish();
    }
    // for_each_pruned_neighbour on the neighbours that record_pruned_neighbours marked (the same
    // runs: the same position and grid), in the same order: the same sums.
    template <class Real, class Fn>
    __device__ void for_each_marked_pruned_neighbour(Real x, Real y, Real z, const SimParams<Real>& p,
                                                     const unsigned* cell_start, const unsigned* masks, unsigned n,
                                                     Fn&& fn) const {
        NeighbourMaskReader mask(masks + mask_thread(), 1ull * n * Threads, kMaskWords);
        const RowFrame<Real> f = row_frame(x, y, z, p);
#pragma unroll
        for (unsigned r = 0; r < kPartials; ++r) {
            const unsigned k = stream_partial(r);
            const OwnRun run = own_run(f, k, p, cell_start);
            for (unsigned s = 0; s < run.length; s += kMaskSpan)
                for (unsigned bits = mask.take(span_end(s, run.length) - s); bits; bits &= bits - 1)
                    fn(run.candidate(s + unsigned(__ffs(int(bits)) - 1)), k);
        }
    }
    // The run of pair k (stream_partial): the rows of partials k and k + kPairs back to back (with one
    // partial a thread, its own alone), the first's candidates at places [0, second), the other's at
    // [second, length). With one thread a particle which rows each partial has is known when
    // compiled (used), and candidate() tests only those.
    static constexpr int kPairHalves = kPartials > 1 ? 2 : 1;
    struct PairRun : RowRun<kPairHalves * kRowsPerPartial> {
        bool used[kPairHalves * kRowsPerPartial];
        unsigned second = 0;
        __device__ unsigned candidate(unsigned c) const {
            return RowRun<kPairHalves * kRowsPerPartial>::candidate(c, [this](int s) { return Threads > 1 || used[s]; });
        }
    };
    template <class Real>
    __device__ PairRun pair_run(const RowFrame<Real>& f, unsigned k, const SimParams<Real>& p,
                                const unsigned* cell_start) const {
        PairRun run;
#pragma unroll
        for (int half = 0; half < kPairHalves; ++half) {
            if (half == 1) run.second = run.length;
#pragma unroll
            for (int s = 0; s < kRowsPerPartial; ++s) {
                const int slot = half * kRowsPerPartial + s;
                const int position = partial_row(lane + Threads * (k + half * kPairs), s);
                unsigned begin, end;
                run.used[slot] = position >= 0;
                run.skip_row(slot);
                if (position >= 0 && pruned_row(f, position, p, cell_start, begin, end)) run.add_row(slot, begin, end);
            }
        }
        if (kPairHalves == 1) run.second = run.length;
        return run;
    }
    // for_each_marked_pruned_neighbour with sums kept by the walk: fn(j, sum) adds neighbour j's terms
    // to sum, and s[k] ends as partial k's sum, in grid.hpp's order. With several partials a thread,
    // each pair's run is one loop over its marks, which moves on to the pair's second partial at its
    // first mark there: a warp runs it until its lane with the most marks is done, where a loop for
    // each partial and each span of it ran every span until the lane with the most marks in that
    // span was (bench/NOTES.md, log 24). A thread of one partial (four threads a particle) keeps the
    // loop a span: measured, it was the faster there.
    template <class Sums, class Real, class Fn>
    __device__ void for_each_marked_pair(Real x, Real y, Real z, const SimParams<Real>& p, const unsigned* cell_start,
                                         const unsigned* masks, unsigned n, Sums (&s)[kPartials], Fn&& fn) const {
        NeighbourMaskReader mask(masks + mask_thread(), 1ull * n * Threads, kMaskWords);
        const RowFrame<Real> f = row_frame(x, y, z, p);
#pragma unroll
        for (unsigned k = 0; k < kPairs; ++k) {
            const PairRun run = pair_run(f, k, p, cell_start);
            Sums sum{};
            if constexpr (kPartials == 1) {
                for (unsigned b = 0; b < run.length; b += kMaskSpan)
                    for (unsigned bits = mask.take(span_end(b, run.length) - b); bits; bits &= bits - 1)
                        fn(run.candidate(b + unsigned(__ffs(int(bits)) - 1)), sum);
                s[k] = sum;
            } else {
                Sums first_sum{};
                bool in_second = false;
                unsigned bits = 0, base = 0, read = 0;
                for (;;) {
                    while (bits == 0 && read < run.length) {  // this lane's next word of marks
                        base = read;
                        read = span_end(read, run.length);
                        bits = mask.take(read - base);
                    }
                    if (bits == 0) break;
                    const unsigned c = base + unsigned(__ffs(int(bits)) - 1);
                    bits &= bits - 1;
                    if (!in_second && c >= run.second) {
                        first_sum = sum;
                        sum = Sums{};
                        in_second = true;
                    }
                    fn(run.candidate(c), sum);
                }
                s[k] = in_second ? first_sum : sum;
                s[k + kPairs] = in_second ? sum : Sums{};
            }
        }
    }
    // The particle's sum of its partials, in grid.hpp's order (for_each_fold: s[q] += s[q + o]),
    // in each of its threads: rounds of o >= Threads within the thread, the rest by warp shuffles.
    template <class Real>
    __device__ Real fold(Real (&s)[kPartials]) const {
#pragma unroll
        for (unsigned o = kSumLanes / 2; o >= Threads && o > 0; o /= 2) {
#pragma unroll
            for (unsigned k = 0; k < o / Threads; ++k) s[k] = s[k] + s[k + o / Threads];
        }
#pragma unroll
        for (unsigned o = Threads / 2; o > 0; o /= 2) s[0] = s[0] + __shfl_xor_sync(mask, s[0], o);
        return s[0];
    }
};

// A neighbour walk's running sums (ParticleThreads::for_each_marked_pair), zero when made with {}.
template <class Real, int N>
struct PartialSums {
    Real v[N];
};

// The end of a density pass in the threads t of sorted particle t.particle, from its partial sums w
// of the fluid's weights: with obstacles their boundary particles bx (x, y, z, Psi_b / m;
// boundary.hpp) added, the partials folded, and rho, p and, into sv[i].w, 1 / rho written.
template <bool Boundary, unsigned Threads, class Real>
__device__ void end_density_pass(const ParticleThreads<Threads>& t, Real (&w)[ParticleThreads<Threads>::kPartials],
                                 Real4<Real> xi, const Real4<Real>* bx, const unsigned* boundary_start,
                                 Real4<Real>* sv, Real* rho_out, Real* prs_out, const SimParams<Real>& p) {
    if constexpr (Boundary)
        t.for_each_pruned_neighbour(xi.x, xi.y, xi.z, p, boundary_start, [&](unsigned j, unsigned k) {
            const Real4<Real> xj = bx[j];
            accumulate_boundary_density(w[k], norm2(xi.x - xj.x, xi.y - xj.y, xi.z - xj.z), xj.w, p);
        });
    const Real w_sum = t.fold(w);
    if (t.lane != 0) return;
    const unsigned i = t.particle;
    const Real rho = density_of(w_sum, Vec3<Real>{xi.x, xi.y, xi.z}, p);
    rho_out[i] = rho;
    prs_out[i] = pressure_of(rho, p);
    sv[i].w = Real(1) / rho;
}

// Boundary: the obstacles' boundary particles bx count too (end_density_pass).
// Which fluid candidates lie within h goes to masks, for the step's later pair kernels.
template <class Real, unsigned Threads, bool Boundary>
__global__ void density_pressure(const Real4<Real>* __restrict__ sx, const unsigned* __restrict__ cell_start,
                                 const Real4<Real>* __restrict__ bx, const unsigned* __restrict__ boundary_start,
                                 Real4<Real>* __restrict__ sv, Real* __restrict__ rho_out, Real* __restrict__ prs_out,
                                 unsigned* __restrict__ masks, unsigned n, DeviceClock<Real>* __restrict__ clock,
                                 bool start, bool adaptive, SimParams<Real> p) {
    wait_for_previous_kernel();
    const ParticleThreads<Threads> t;
    if (start && t.particle == 0 && t.lane == 0) start_step(clock, p, adaptive);
    if (t.particle >= n) return;  // a particle's threads leave together
    const unsigned i = t.particle;
    const Real4<Real> xi = sx[i];
    Real w[t.kPartials] = {};
    t.record_pruned_neighbours(xi.x, xi.y, xi.z, p, cell_start, masks, n, [&](unsigned j, unsigned k) {
        const Real4<Real> xj = sx[j];
        const Real gap = support_gap(norm2(xi.x - xj.x, xi.y - xj.y, xi.z - xj.z), p.kernel);
        add_density_term(w[k], density_term_of_gap(gap, p));
        return gap;
    });
    end_density_pass<Boundary>(t, w, xi, bx, boundary_start, sv, rho_out, prs_out, p);
}

// Surface tension's normals (effects.hpp), into sn (w unused: one 16-byte load per neighbour).
template <class Real, unsigned Threads>
__global__ void surface_normals(const Real4<Real>* __restrict__ sx, const Real4<Real>* __restrict__ sv,
                                const unsigned* __restrict__ cell_start, const unsigned* __restrict__ masks,
                                Real4<Real>* __restrict__ sn, unsigned n, SimParams<Real> p) {
    wait_for_previous_kernel();
    const ParticleThreads<Threads> t;
    if (t.particle >= n) return;
    const unsigned i = t.particle;
    const Real4<Real> xi = sx[i];
    Real nx[t.kPartials] = {}, ny[t.kPartials] = {}, nz[t.kPartials] = {};
    t.for_each_marked_pruned_neighbour(xi.x, xi.y, xi.z, p, cell_start, masks, n, [&](unsigned j, unsigned k) {
        const Real4<Real> xj = sx[j];
        accumulate_normal(nx[k], ny[k], nz[k], xi.x - xj.x, xi.y - xj.y, xi.z - xj.z, sv[j].w, p);
    });
    const Real4<Real> ni{t.fold(nx), t.fold(ny), t.fold(nz), Real(0)};
    if (t.lane == 0) sn[i] = ni;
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
    const unsigned key = sort_key(xn.x, xn.y, xn.z, p);
    const unsigned rank = take_rank(key, next);  // first: the stores and the check below overlap its round trip
    const unsigned id = sorted_ids[s];
    x[id] = {xn.x, xn.y, xn.z};
    v[id] = {vn.x, vn.y, vn.z};
    const int bad = nonfinite_quantity(prs_s, vn, xn);
    if (bad >= 0) atomicMin(&first_bad[bad], (clock->steps << 32) | id);  // earliest step, then lowest id
    record_bin(id, key, rank, next);
}

// Where the force pass puts a particle's result: integrated, the new state in id order and its
// next bins (finish_particle); with DFSPH, v* and XSPH's u (cell order) for the solves.
template <class Real>
struct ForcePassOut {
    const unsigned* sorted_ids;
    Real3<Real>* x;
    Real3<Real>* v;
    NextBins next;
    Real4<Real>* sw;
    Real4<Real>* su;
    unsigned long long* first_bad;
};

// The end of sorted particle i's force pass (one thread of it), from its summed force density f and
// XSPH's u: its acceleration, then the integration over the step's dt (clock->step_dt, which the
// warp layout's kernel loads at its start: a round trip off the end of its chain, log 29), or with
// DFSPH v*; v2 and a2 for the step's maxima.
template <unsigned Effects, class Real>
__device__ void end_force_pass(unsigned i, Real4<Real> xi, Real4<Real> vi, Real pi, Vec3<Real> f, Vec3<Real> u,
                               const ForcePassOut<Real>& out, const DeviceClock<Real>* clock, Real dt,
                               const SimParams<Real>& p, Real& v2, Real& a2) {
    Vec3<Real> xn{xi.x, xi.y, xi.z}, vn{vi.x, vi.y, vi.z};
    const Vec3<Real> a = acceleration<Effects>(f, xn, pi, vi.w, p);
    if (p.force_pass_predicts) {  // v* = v + dt a_nonpressure, for the density solve; the drift kernel moves
        const Vec3<Real> w = kick(vn, a, dt);
        out.sw[i] = {w.x, w.y, w.z, Real(0)};
        out.su[i] = {u.x, u.y, u.z, Real(0)};
    } else {
        integrate<Effects>(xn, vn, a, u, dt, p);
        finish_particle(i, xn, vn, pi, out.sorted_ids, out.x, out.v, out.next, clock, out.first_bad, p);
        v2 = norm2(vn.x, vn.y, vn.z);
    }
    a2 = norm2(a.x, a.y, a.z);  // with DFSPH without pressure (dfsph.hpp); its v2: the drift's
}

// The end of a force pass in the threads t of sorted particle t.particle, from their partial sums
// s (force density x, y, z, then XSPH's u x, y, z): with obstacles their boundary particles' forces
// added, the partials folded, then end_force_pass in the particle's first thread.
template <unsigned Effects, unsigned Threads, class Real>
__device__ void end_force_sums(const ParticleThreads<Threads>& t, Real (&s)[6][ParticleThreads<Threads>::kPartials],
                               Real4<Real> xi, Real4<Real> vi, Real pi, const Real4<Real>* bx,
                               const unsigned* boundary_start, const ForcePassOut<Real>& out,
                               const DeviceClock<Real>* clock, Real dt, const SimParams<Real>& p, Real& v2,
                               Real& a2) {
    if constexpr (has(Effects, kObstacles)) {
        const Real push = pi > Real(0) ? pi : Real(0);
        t.for_each_pruned_neighbour(xi.x, xi.y, xi.z, p, boundary_start, [&](unsigned j, unsigned k) {
            const Real4<Real> xj = bx[j];
            accumulate_boundary_force<Effects>(s[0][k], s[1][k], s[2][k], xi.x - xj.x, xi.y - xj.y, xi.z - xj.z,
                                               vi.x, vi.y, vi.z, xj.w, push, vi.w, p);
        });
    }
    const Vec3<Real> f{t.fold(s[0]), t.fold(s[1]), t.fold(s[2])};
    Vec3<Real> u{0, 0, 0};
    if constexpr (has(Effects, kXsph)) u = {t.fold(s[3]), t.fold(s[4]), t.fold(s[5])};
    if (t.lane == 0) end_force_pass<Effects>(t.particle, xi, vi, pi, f, u, out, clock, dt, p, v2, a2);
}

// sn: the surface normals, read only with surface tension; bx, boundary_start: the obstacles'
// boundary particles, read only with obstacles; masks: the density kernel's.
// The seed's force kernel (pressure and viscosity) in float at one thread a particle: registers
// capped so that 8 blocks fit an SM, as they did before the masks.
template <class Real, unsigned Effects, unsigned Threads>
constexpr int kForceMinBlocks = (sizeof(Real) == 4 && Threads == 1 && (Effects & ~kViscosity) == 0) ? 8 : 1;

template <class Real, unsigned Effects, unsigned Threads>
__global__ void __launch_bounds__(kBlock, kForceMinBlocks<Real, Effects, Threads>) forces_integrate(const Real4<Real>* __restrict__ sx, const Real4<Real>* __restrict__ sv,
                                 const Real4<Real>* __restrict__ sn, const Real* __restrict__ prs,
                                 const unsigned* __restrict__ cell_start, const Real4<Real>* __restrict__ bx,
                                 const unsigned* __restrict__ boundary_start,
                                 const unsigned* __restrict__ sorted_ids, Real3<Real>* __restrict__ x,
                                 Real3<Real>* __restrict__ v, NextBins next,
                                 Real4<Real>* __restrict__ sw, Real4<Real>* __restrict__ su,
                                 DeviceClock<Real>* __restrict__ clock, unsigned long long* __restrict__ first_bad,
                                 const unsigned* __restrict__ masks, unsigned n, bool adaptive, SimParams<Real> p) {
    wait_for_previous_kernel();
    const ParticleThreads<Threads> t;
    constexpr unsigned P = ParticleThreads<Threads>::kPartials;
    const ForcePassOut<Real> out{sorted_ids, x, v, next, sw, su, first_bad};
    Real v2 = 0, a2 = 0;
    if (t.particle < n) {  // a particle's threads are all in or all out
        const unsigned i = t.particle;
        const Real4<Real> xi = sx[i], vi = sv[i];
        const Real pi = prs[i];
        constexpr bool normals = has(Effects, kSurfaceTension);
        const Real4<Real> ni = normals ? sn[i] : Real4<Real>{};
        // force density, XSPH's correction: partial sums
        PartialSums<Real, 6> s[P];
        t.for_each_marked_pair(xi.x, xi.y, xi.z, p, cell_start, masks, n, s, [&](unsigned j, PartialSums<Real, 6>& a) {
            const Real4<Real> xj = sx[j], vj = sv[j];
            const Real4<Real> nj = normals ? sn[j] : Real4<Real>{};
            accumulate_force<Effects>(a.v[0], a.v[1], a.v[2], a.v[3], a.v[4], a.v[5], xi.x - xj.x, xi.y - xj.y,
                                      xi.z - xj.z, vj.x - vi.x, vj.y - vi.y, vj.z - vi.z, ni.x - nj.x, ni.y - nj.y,
                                      ni.z - nj.z, pi, prs[j], vi.w, vj.w, p);
        });
        Real sums[6][P];
#pragma unroll
        for (unsigned k = 0; k < P; ++k)
#pragma unroll
            for (int c = 0; c < 6; ++c) sums[c][k] = s[k].v[c];
        // dt loaded here, not at the start: in the seed's kernel a register more across the loop spills
        end_force_sums<Effects>(t, sums, xi, vi, pi, bx, boundary_start, out, clock, clock->step_dt, p, v2, a2);
    }
    // the maxima only set adaptive steps; a step past t_end keeps those of the last one taken
    if (!adaptive || clock->step_dt == Real(0)) return;
    reduce_step_maxima(v2, a2, clock);
}

// --- A warp a particle: the density and force kernels of small scenes (bench/NOTES.md, log 27) ---
// With kSumLanes threads a particle, a scene of a few thousand particles runs each pair kernel as
// one thread's chain of dependent steps a partial, at about one warp a scheduler: the kernel takes
// as long as that chain, not as long as the device takes to issue the work (NOTES, logs 13 and 21).
// Here the 32 lanes of a warp share one particle's candidates. Its stream is its partials' runs one
// after another (partial q's rows in increasing position, each in increasing sorted index: the run a
// thread of kSumLanes walks, ParticleThreads::own_run); lane l takes the stream's candidates l, l +
// 32, ..., a round of 32 at a time, each round's terms go to shared memory, and lane q < kSumLanes
// adds partial q's of them in order, with the operations every other loop runs (stages.hpp: the
// terms and their additions apart): the same bits. The costly part of a term (for the forces a
// square root and a division) runs on all lanes at once; a partial's chain keeps its additions. The
// density kernel records the masks as kSumLanes threads a particle do (lane q partial q's), so the
// step's other pair kernels (normals, DFSPH's) run in that layout, unchanged.
constexpr unsigned kWarp = 32;

// A particle's stream of candidates: its rows in stream order (partial 0's, partial 1's, ...), the
// r-th row of that order in slot r (a pruned-away row is empty).
struct WarpStream : RowRun<kRowPositions> {
    unsigned start[kSumLanes + 1];  // partial q's places are [start[q], start[q + 1])
    // start[q] and start[q + 1] for a q known only at run time (no indexed register array: local memory)
    __device__ void partial_places(unsigned q, unsigned& begin, unsigned& end) const {
        begin = start[0];
        end = start[1];
#pragma unroll
        for (unsigned k = 1; k < kSumLanes; ++k)
            if (q == k) begin = start[k], end = start[k + 1];
    }
};

struct WarpParticle {
    unsigned particle, lane;
    __device__ WarpParticle()
        : particle(unsigned((1ull * blockIdx.x * blockDim.x + threadIdx.x) / kWarp)), lane(threadIdx.x % kWarp) {}
    // Lane q < kSumLanes adds partial q; with these it is that partial's thread of kSumLanes a particle.
    __device__ bool adds() const { return lane < kSumLanes; }
    // That thread for sorted particle i.
    __device__ ParticleThreads<kSumLanes> partial_thread(unsigned i) const {
        return ParticleThreads<kSumLanes>(i, lane, low_bits(kSumLanes));
    }
    // The rows around (x, y, z) as grid entries: lane r < kRowPositions's the pruned row at position r
    // (grid.hpp), its particles cell_start[first] to cell_start[last]; first = last where it has none.
    template <class Real>
    __device__ void row_columns(Real x, Real y, Real z, const SimParams<Real>& p, unsigned& first, unsigned& last) const {
        first = last = 0;
        if (lane < kRowPositions && !pruned_row_columns(row_frame(x, y, z, p), int(lane), p, first, last)) first = last = 0;
    }
    // The stream of those rows, which every lane gathers.
    __device__ WarpStream stream(unsigned first, unsigned last, const unsigned* cell_start) const {
        const bool kept = first != last;
        const unsigned begin = kept ? cell_start[first] : 0u, end = kept ? cell_start[last] : 0u;
        WarpStream s;
        int r = 0;
#pragma unroll
        for (unsigned q = 0; q < kSumLanes; ++q) {
            s.start[q] = s.length;
#pragma unroll
            for (int k = 0; k < kRowsPerPartial; ++k) {
                const int position = partial_row(q, k);
                if (position < 0) continue;
                s.add_row(r++, __shfl_sync(~0u, begin, position), __shfl_sync(~0u, end, position));
            }
        }
        s.start[kSumLanes] = s.length;
        return s;
    }
    template <class Real>
    __device__ WarpStream stream(Real x, Real y, Real z, const SimParams<Real>& p, const unsigned* cell_start) const {
        unsigned first, last;
        row_columns(x, y, z, p, first, last);
        return stream(first, last, cell_start);
    }
    // The marks as words (the masks as kSumLanes threads a particle read them): partial q's
    // ceil(run / 32) words, one after another. A lane's word k: where it lies in masks (~0ull past
    // their capacity, where all candidates are marked: NeighbourMaskReader), the stream place of its
    // first bit, and which of its bits lie in its partial (none for k past the words).
    struct MarkWord {
        unsigned long long at;
        unsigned place, valid;
    };
    struct MarkWords {
        unsigned before[kSumLanes + 1];  // the words before partial q's (before[kSumLanes]: all)
        MarkWord first;                  // this lane's word of the first batch of 32
    };
    __device__ __forceinline__ MarkWord mark_word(const WarpStream& s, const unsigned (&before)[kSumLanes + 1],
                                                  unsigned k, unsigned n) const {
        if (k >= before[kSumLanes]) return {~0ull, 0, 0};
        unsigned q = 0;
#pragma unroll
        for (unsigned qq = 1; qq < kSumLanes; ++qq)
            if (k >= before[qq]) q = qq;
        unsigned q_before = 0;
#pragma unroll
        for (unsigned qq = 1; qq < kSumLanes; ++qq)
            if (q == qq) q_before = before[qq];
        unsigned begin, end;
        s.partial_places(q, begin, end);
        const unsigned w = k - q_before, place = begin + 32 * w;
        const unsigned long long at = w < ParticleThreads<kSumLanes>::kMaskWords
                                          ? w * (1ull * n * kSumLanes) + 1ull * particle * kSumLanes + q
                                          : ~0ull;
        return {at, place, low_bits(end - place < 32 ? end - place : 32)};
    }
    // From the stream alone, so that the force kernel finds them before it waits for the masks.
    __device__ __forceinline__ MarkWords mark_words(const WarpStream& s, unsigned n) const {
        MarkWords m;
        m.before[0] = 0;
#pragma unroll
        for (unsigned q = 0; q < kSumLanes; ++q) m.before[q + 1] = m.before[q] + (s.start[q + 1] - s.start[q] + 31) / 32;
        m.first = mark_word(s, m.before, lane, n);
        return m;
    }
    // The marked candidates of the stream, a round of up to 32 at a time: lane l stores term_of(j) of
    // the round's l-th into terms (this warp's 32), then lane q < kSumLanes calls add(term) for
    // partial q's, in order.
    template <class Term, class TermFn, class AddFn>
    __device__ void for_each_marked_round(const WarpStream& s, const MarkWords& mark_words, const unsigned* masks,
                                          unsigned n, Term* terms, TermFn&& term_of, AddFn&& add) const {
        const unsigned words = mark_words.before[kSumLanes];
        for (unsigned batch = 0; batch < words; batch += kWarp) {
            // this lane's word: its marks and the place of its first bit
            const MarkWord word = batch == 0 ? mark_words.first : mark_word(s, mark_words.before, batch + lane, n);
            const unsigned bits = word.valid & (word.valid == 0 ? 0u : word.at == ~0ull ? ~0u : masks[word.at]);
            const unsigned place = word.place;
            // the marks before this lane's word, of the batch's
            const unsigned count = __popc(bits);
            unsigned inclusive = count;
#pragma unroll
            for (unsigned o = 1; o < kWarp; o *= 2) {
                const unsigned below = __shfl_up_sync(~0u, inclusive, o);
                if (lane >= o) inclusive += below;
            }
            const unsigned before = inclusive - count;
            const unsigned marks = __shfl_sync(~0u, inclusive, kWarp - 1);
            const unsigned batch_words = words - batch < kWarp ? words - batch : kWarp;
            for (unsigned round = 0; round < marks; round += kWarp) {
                // this lane's mark: the rank-th of the batch, in the last word with fewer marks before it
                const unsigned rank = round + lane;
                unsigned word = 0;
                for (unsigned w = 1; w < batch_words; ++w)
                    if (__shfl_sync(~0u, before, w) <= rank) word = w;
                const unsigned word_bits = __shfl_sync(~0u, bits, word), word_before = __shfl_sync(~0u, before, word);
                const unsigned word_place = __shfl_sync(~0u, place, word);
                const bool live = rank < marks;
                const unsigned c = live ? word_place + __fns(word_bits, 0, int(rank - word_before) + 1) : 0;
                if (live) terms[lane] = term_of(s.candidate(c));
                // partial q's marks of the round are the lanes [lo, hi): the ranks follow the places
                unsigned lo = 0, hi = 0;
#pragma unroll
                for (unsigned q = 0; q <= kSumLanes; ++q) {
                    const unsigned below = __popc(__ballot_sync(~0u, live && c < s.start[q]));
                    if (lane == q) lo = below;
                    if (lane + 1 == q) hi = below;
                }
                __syncwarp();
                if (adds())
                    for (unsigned m = lo; m < hi; ++m) add(terms[m]);
                __syncwarp();
            }
        }
    }
};

// density_pressure's work, a warp a particle, the warp of id t.particle: before its wait it reads
// the particle's position in id order (x, which the sort reads too: the same bits as its sorted
// copy) and finds its rows' places in the grid, so that after it only the grid's starts and the
// particle's sorted index (sorted_of, the sort's) stand between it and the candidates (log 29).
template <class Real, bool Boundary>
__global__ void __launch_bounds__(kBlock) density_pressure_warp(
    const Real3<Real>* __restrict__ x, const unsigned* __restrict__ sorted_of, const Real4<Real>* __restrict__ sx,
    const unsigned* __restrict__ cell_start, const Real4<Real>* __restrict__ bx,
    const unsigned* __restrict__ boundary_start, Real4<Real>* __restrict__ sv, Real* __restrict__ rho_out,
    Real* __restrict__ prs_out, unsigned* __restrict__ masks, unsigned n, DeviceClock<Real>* __restrict__ clock,
    bool start, bool adaptive, SimParams<Real> p) {
    const WarpParticle t;
    Real4<Real> xi{};
    unsigned first = 0, last = 0;
    if (t.particle < n) {
        const Real3<Real> x_id = x[t.particle];
        xi = {x_id.x, x_id.y, x_id.z, Real(0)};
        t.row_columns(xi.x, xi.y, xi.z, p, first, last);
    }
    wait_for_previous_kernel();
    if (start && t.particle == 0 && t.lane == 0) start_step(clock, p, adaptive);
    if (t.particle >= n) return;  // a particle's warp leaves together
    const unsigned i = sorted_of[t.particle];
    const WarpStream s = t.stream(first, last, cell_start);
    __shared__ Real block_terms[kBlock];
    Real* terms = block_terms + (threadIdx.x & ~(kWarp - 1));
    unsigned own_begin, own_end;
    s.partial_places(t.lane, own_begin, own_end);
    NeighbourMaskWriter mask(masks + (1ull * i * kSumLanes + (t.adds() ? t.lane : 0)), 1ull * n * kSumLanes,
                             ParticleThreads<kSumLanes>::kMaskWords);
    Real w = 0;
    // each round's candidate is loaded a round ahead: the load overlaps the round before it
    Real4<Real> xj_next = t.lane < s.length ? sx[s.candidate(t.lane)] : Real4<Real>{};
    for (unsigned base = 0; base < s.length; base += kWarp) {
        const unsigned c = base + t.lane;
        const Real4<Real> xj = xj_next;
        if (c + kWarp < s.length) xj_next = sx[s.candidate(c + kWarp)];
        Real term = 0;
        bool near = false;
        if (c < s.length) {
            const Real r2 = norm2(xi.x - xj.x, xi.y - xj.y, xi.z - xj.z);
            term = density_term(r2, p);
            near = in_support(r2, p.kernel);
        }
        // the round's near terms, packed in order: a term outside the support is exactly 0
        // (kernels.hpp) and w is never -0, so the near ones alone give the other density kernels'
        // bits, and an adder's chain is its share's near terms, a fixed run of loads that pipelines
        // (a walk of the near bits was a chain of their positions: log 29)
        const unsigned near_lanes = __ballot_sync(~0u, near);
        if (near) terms[__popc(near_lanes & low_bits(t.lane))] = term;
        __syncwarp();
        const unsigned lo = own_begin > base ? own_begin : base, hi = own_end < base + kWarp ? own_end : base + kWarp;
        if (t.adds() && lo < hi) {
            mask.append((near_lanes >> (lo - base)) & low_bits(hi - lo), hi - lo);
            const unsigned near_end = __popc(near_lanes & low_bits(hi - base));
#pragma unroll 4
            for (unsigned m = __popc(near_lanes & low_bits(lo - base)); m < near_end; ++m) add_density_term(w, terms[m]);
        }
        __syncwarp();
    }
    if (!t.adds()) return;
    mask.finish();
    Real partial_sum[1] = {w};
    end_density_pass<Boundary>(t.partial_thread(i), partial_sum, xi, bx, boundary_start, sv, rho_out, prs_out, p);
}

// forces_integrate's work, a warp a particle (its parameters too: the launch picks either).
template <class Real, unsigned Effects>
__global__ void __launch_bounds__(kBlock) forces_integrate_warp(
    const Real4<Real>* __restrict__ sx, const Real4<Real>* __restrict__ sv, const Real4<Real>* __restrict__ sn,
    const Real* __restrict__ prs, const unsigned* __restrict__ cell_start, const Real4<Real>* __restrict__ bx,
    const unsigned* __restrict__ boundary_start, const unsigned* __restrict__ sorted_ids, Real3<Real>* __restrict__ x,
    Real3<Real>* __restrict__ v, NextBins next, Real4<Real>* __restrict__ sw, Real4<Real>* __restrict__ su,
    DeviceClock<Real>* __restrict__ clock, unsigned long long* __restrict__ first_bad,
    const unsigned* __restrict__ masks, unsigned n, bool adaptive, SimParams<Real> p) {
    const WarpParticle t;
    // before the wait, the particle's rows and where its marks lie: the sorted positions and the grid
    // come from the sort, before the kernel this one follows (wait_for_previous_kernel)
    Real4<Real> xi{};
    WarpStream s{};
    WarpParticle::MarkWords mark_words{};
    if (t.particle < n) {
        xi = sx[t.particle];
        s = t.stream(xi.x, xi.y, xi.z, p, cell_start);
        mark_words = t.mark_words(s, n);
    }
    wait_for_previous_kernel();
    const Real dt = clock->step_dt;
    const ForcePassOut<Real> out{sorted_ids, x, v, next, sw, su, first_bad};
    __shared__ ForceTerm<Real> block_terms[kBlock];
    Real v2 = 0, a2 = 0;
    if (t.particle < n) {  // a particle's warp is all in or all out
        const unsigned i = t.particle;
        const Real4<Real> vi = sv[i];
        const Real pi = prs[i];
        constexpr bool normals = has(Effects, kSurfaceTension);
        const Real4<Real> ni = normals ? sn[i] : Real4<Real>{};
        // partial lane's force density and XSPH's correction (lanes < kSumLanes)
        Real fx = 0, fy = 0, fz = 0, ux = 0, uy = 0, uz = 0;
        t.for_each_marked_round(
            s, mark_words, masks, n, block_terms + (threadIdx.x & ~(kWarp - 1)),
            [&](unsigned j) {
                const Real4<Real> xj = sx[j], vj = sv[j];
                const Real4<Real> nj = normals ? sn[j] : Real4<Real>{};
                return force_term<Effects>(xi.x - xj.x, xi.y - xj.y, xi.z - xj.z, vj.x - vi.x, vj.y - vi.y,
                                           vj.z - vi.z, ni.x - nj.x, ni.y - nj.y, ni.z - nj.z, pi, prs[j], vi.w,
                                           vj.w, p);
            },
            [&](const ForceTerm<Real>& term) { add_force_term<Effects>(fx, fy, fz, ux, uy, uz, term); });
        if (t.adds()) {
            Real sums[6][1] = {{fx}, {fy}, {fz}, {ux}, {uy}, {uz}};
            end_force_sums<Effects>(t.partial_thread(t.particle), sums, xi, vi, pi, bx, boundary_start, out, clock, dt,
                                    p, v2, a2);
        }
    }
    // the maxima only set adaptive steps; a step past t_end keeps those of the last one taken
    if (!adaptive || dt == Real(0)) return;
    reduce_step_maxima(v2, a2, clock);
}

// --- DFSPH (dfsph.hpp) ------------------------------------------------------------------------
// Per step: the factor kernel; the divergence solve on sv; the force kernel without pressure, which
// writes v* (sw) and XSPH's u (su) instead of integrating; the density solve on sw; the drift. A
// solve is a source kernel, then a conditional while node of the step's graph whose body is an
// apply kernel and a source kernel: each source kernel's last block decides (dfsph_done) whether
// the body runs again, so the iterations take no host round trip and no launches beyond their own.
// A step past advance()'s end (step_dt = 0) must change nothing: there every DFSPH kernel but the
// drift (which then moves nothing) leaves all as it was, and each solve stops at once.

// One solve's state on the device: the source pass's error sum and finished blocks (reset by its
// last block), and the iterations applied this step and since the solver was made.
struct DfsphSolveState {
    unsigned long long error_sum;
    unsigned blocks_done;
    int iterations;
    unsigned long long last_error;  // the error sum the last decision saw
    long long iterations_total;
};

// What the host reads after a run of steps: the clock, the first non-finite values' steps and
// ids, and the solves' states, gathered by one thread into pinned host memory, so that a check
// costs one launch and one synchronisation, not a synchronous copy per buffer.
template <class Real>
struct StepChecks {
    DeviceClock<Real> clock;
    unsigned long long first_bad[3];
    DfsphSolveState solves[2];
};
template <class Real>
__global__ void gather_step_checks(StepChecks<Real>* __restrict__ out, const DeviceClock<Real>* __restrict__ clock,
                                   const unsigned long long* __restrict__ first_bad,
                                   const DfsphSolveState* __restrict__ solves) {
    out->clock = *clock;
    for (int k = 0; k < 3; ++k) out->first_bad[k] = first_bad[k];
    if (solves)
        for (int k = 0; k < 2; ++k) out->solves[k] = solves[k];
}

// alpha_i and gs_i into sg[i] = (gs, alpha); its first thread starts both solves' counts.
template <class Real, unsigned Threads, bool Boundary>
__global__ void dfsph_factor_kernel(const Real4<Real>* __restrict__ sx, const unsigned* __restrict__ cell_start,
                                    const unsigned* __restrict__ masks,
                                    const Real4<Real>* __restrict__ bx, const unsigned* __restrict__ boundary_start,
                                    Real4<Real>* __restrict__ sg, DfsphSolveState* __restrict__ solves,
                                    const DeviceClock<Real>* __restrict__ clock, unsigned n, SimParams<Real> p) {
    const ParticleThreads<Threads> t;
    if (clock->step_dt == Real(0)) return;
    if (t.particle == 0 && t.lane == 0) solves[0].iterations = solves[1].iterations = 0;
    if (t.particle >= n) return;
    constexpr unsigned P = ParticleThreads<Threads>::kPartials;
    const unsigned i = t.particle;
    const Real4<Real> xi = sx[i];
    Real gx[P] = {}, gy[P] = {}, gz[P] = {}, g2[P] = {}, ox[P] = {}, oy[P] = {}, oz[P] = {};
    t.for_each_marked_pruned_neighbour(xi.x, xi.y, xi.z, p, cell_start, masks, n, [&](unsigned j, unsigned k) {
        const Real4<Real> xj = sx[j];
        accumulate_dfsph_factor(gx[k], gy[k], gz[k], g2[k], xi.x - xj.x, xi.y - xj.y, xi.z - xj.z, p);
    });
    if constexpr (Boundary)
        t.for_each_pruned_neighbour(xi.x, xi.y, xi.z, p, boundary_start, [&](unsigned j, unsigned k) {
            const Real4<Real> xj = bx[j];
            accumulate_boundary_gradient(ox[k], oy[k], oz[k], xi.x - xj.x, xi.y - xj.y, xi.z - xj.z, xj.w, p);
        });
    const Vec3<Real> g{t.fold(gx), t.fold(gy), t.fold(gz)};
    const Real g2_sum = t.fold(g2);
    const Vec3<Real> o{t.fold(ox), t.fold(oy), t.fold(oz)};
    if (t.lane != 0) return;
    const Vec3<Real> gs = static_gradient(o, Vec3<Real>{xi.x, xi.y, xi.z}, p);
    sg[i] = {gs.x, gs.y, gs.z, dfsph_alpha(g, g2_sum, gs, p)};
}

// Source pass of `solve` on the velocities vel (xyz): k[i], and the error summed into the solve's
// state; the grid's last block to finish decides whether the solve goes on (its while node's
// condition) and resets the sum for the next pass. A warm start's pass (warm) sets the solve's
// kappa[i] from the last step's instead, and decides nothing.
template <class Real, unsigned Threads>
__global__ void dfsph_source_kernel(const Real4<Real>* __restrict__ sx, const Real4<Real>* __restrict__ vel,
                                    const unsigned* __restrict__ cell_start, const unsigned* __restrict__ masks,
                                    const Real4<Real>* __restrict__ sg,
                                    const Real* __restrict__ rho, Real* __restrict__ k_out, Real* __restrict__ kappa,
                                    DfsphSolveState* __restrict__ state, DfsphSolve solve, bool warm,
                                    cudaGraphConditionalHandle go_on, const DeviceClock<Real>* __restrict__ clock,
                                    unsigned n, SimParams<Real> p) {
    const ParticleThreads<Threads> t;
    constexpr unsigned P = ParticleThreads<Threads>::kPartials;
    const Real dt = clock->step_dt;
    unsigned long long error = 0;
    if (t.particle < n && dt > Real(0)) {
        const unsigned i = t.particle;
        const Real4<Real> xi = sx[i], vi = vel[i];
        Real div[P] = {};
        t.for_each_marked_pruned_neighbour(xi.x, xi.y, xi.z, p, cell_start, masks, n, [&](unsigned j, unsigned k) {
            const Real4<Real> xj = sx[j], vj = vel[j];
            accumulate_dfsph_divergence(div[k], xi.x - xj.x, xi.y - xj.y, xi.z - xj.z, vi.x - vj.x, vi.y - vj.y,
                                        vi.z - vj.z, p);
        });
        const Real d = t.fold(div);
        if (t.lane == 0) {
            const Real4<Real> g = sg[i];
            const Real excess = dfsph_excess(solve, d, Vec3<Real>{vi.x, vi.y, vi.z}, Vec3<Real>{g.x, g.y, g.z}, rho[i], dt, p);
            if (warm) {
                kappa[i] = dfsph_warm_kappa(excess, kappa[i]);
            } else {
                const DfsphSource<Real> s = dfsph_source(excess, g.w, dt, p);
                k_out[i] = s.k;
                error = s.error;
            }
        }
    }
    if (warm) return;
    // the block's sum (integers: any order gives the same), one atomic per block
    for (int o = 16; o > 0; o >>= 1) error += __shfl_down_sync(0xffffffffu, error, o);
    __shared__ unsigned long long warp_error[kBlock / 32];
    __shared__ bool last_block;
    if ((threadIdx.x & 31) == 0) warp_error[threadIdx.x / 32] = error;
    __syncthreads();
    if (threadIdx.x == 0) {
        for (int w = 1; w < kBlock / 32; ++w) error += warp_error[w];
        atomicAdd(&state->error_sum, error);
        __threadfence();
        last_block = atomicAdd(&state->blocks_done, 1u) == gridDim.x - 1;
    }
    __syncthreads();
    if (!last_block || threadIdx.x != 0) return;
    __threadfence();
    const unsigned long long sum = atomicAdd(&state->error_sum, 0ull);  // every block's share is in
    const bool done = dt == Real(0) || dfsph_done(solve, state->iterations, sum, n, p);
    if (dt > Real(0)) state->last_error = sum;
    state->error_sum = 0;
    state->blocks_done = 0;
    if (!done) {
        ++state->iterations;
        ++state->iterations_total;
    }
    cudaGraphSetConditional(go_on, done ? 0u : 1u);
}

// Apply pass: vel[i] -= dt (sum_j m (k_i + k_j) grad W_ij + 2 k_i gs_i); with kappa, k_i also into it.
template <class Real, unsigned Threads>
__global__ void dfsph_apply_kernel(const Real4<Real>* __restrict__ sx, Real4<Real>* __restrict__ vel,
                                   const unsigned* __restrict__ cell_start, const unsigned* __restrict__ masks,
                                   const Real4<Real>* __restrict__ sg,
                                   const Real* __restrict__ k, Real* __restrict__ kappa,
                                   const DeviceClock<Real>* __restrict__ clock, unsigned n, SimParams<Real> p) {
    const ParticleThreads<Threads> t;
    if (t.particle >= n || clock->step_dt == Real(0)) return;
    constexpr unsigned P = ParticleThreads<Threads>::kPartials;
    const unsigned i = t.particle;
    const Real4<Real> xi = sx[i];
    const Real ki = k[i];
    Real ax[P] = {}, ay[P] = {}, az[P] = {};
    t.for_each_marked_pruned_neighbour(xi.x, xi.y, xi.z, p, cell_start, masks, n, [&](unsigned j, unsigned q) {
        const Real4<Real> xj = sx[j];
        accumulate_dfsph_pressure(ax[q], ay[q], az[q], xi.x - xj.x, xi.y - xj.y, xi.z - xj.z, ki + k[j], p);
    });
    const Vec3<Real> a{t.fold(ax), t.fold(ay), t.fold(az)};
    if (t.lane != 0) return;
    const Real4<Real> g = sg[i], vi = vel[i];
    const Vec3<Real> v = dfsph_apply(Vec3<Real>{vi.x, vi.y, vi.z}, a, ki, Vec3<Real>{g.x, g.y, g.z}, clock->step_dt);
    vel[i] = {v.x, v.y, v.z, vi.w};
    if (kappa) kappa[i] += ki;
}

// DFSPH's step end: the pressure rho^2 (kappa + kappa_v), the drift with the solved velocity sw and
// u (su); both kappas into id order for the next step.
template <class Real, unsigned Effects>
__global__ void dfsph_drift_kernel(const Real4<Real>* __restrict__ sx, const Real4<Real>* __restrict__ sw,
                                   const Real4<Real>* __restrict__ su, const Real* __restrict__ rho,
                                   const Real* __restrict__ kappa,
                                   const Real* __restrict__ kappa_v, Real* __restrict__ kappa_id,
                                   Real* __restrict__ kappa_v_id, Real* __restrict__ prs,
                                   const unsigned* __restrict__ sorted_ids,
                                   Real3<Real>* __restrict__ x, Real3<Real>* __restrict__ v,
                                   NextBins next, DeviceClock<Real>* __restrict__ clock,
                                   unsigned long long* __restrict__ first_bad, unsigned n, bool adaptive,
                                   SimParams<Real> p) {
    const unsigned s = blockIdx.x * blockDim.x + threadIdx.x;
    Real v2 = 0;
    const Real dt = clock->step_dt;
    if (s < n) {
        const Real pressure = rho[s] * rho[s] * (kappa[s] + kappa_v[s]);
        prs[s] = pressure;
        const Real4<Real> xs = sx[s], w = sw[s], u = su[s];
        Vec3<Real> xn{xs.x, xs.y, xs.z}, vn{w.x, w.y, w.z};
        drift<Effects>(xn, vn, Vec3<Real>{u.x, u.y, u.z}, dt, p);
        finish_particle(s, xn, vn, pressure, sorted_ids, x, v, next, clock, first_bad, p);
        kappa_id[sorted_ids[s]] = kappa[s];  // the next step's warm starts
        kappa_v_id[sorted_ids[s]] = kappa_v[s];
        v2 = norm2(vn.x, vn.y, vn.z);
    }
    if (!adaptive || dt == Real(0)) return;
    reduce_step_maxima(v2, Real(0), clock);  // the acceleration's maximum: the force kernel's
}

// --- foam (foam.hpp) --------------------------------------------------------------------------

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

// A diffuse particle in two 4-vectors: (x, lifetime) and (v, kind).
template <class Real>
struct DiffuseSlot {
    Real4<Real> x, v;
};
template <class Real>
__device__ inline DiffuseParticle<Real> unpack(const DiffuseSlot<Real>& s) {
    return {{s.x.x, s.x.y, s.x.z}, s.x.w, {s.v.x, s.v.y, s.v.z}, s.v.w};
}
template <class Real>
__device__ inline DiffuseSlot<Real> pack(const DiffuseParticle<Real>& d) {
    return {{d.x.x, d.x.y, d.x.z, d.lifetime}, {d.v.x, d.v.y, d.v.z, d.kind}};
}

// The diffuse particles' count, and the emitted and dropped totals (foam_counts()).
struct FoamCounters {
    unsigned alive;
    unsigned long long emitted, dropped;
};

// Per sorted fluid particle (one thread, all its partials): its potentials and emission count,
// both by particle id. un: the outward unit normals.
template <class Real>
__global__ void foam_potentials_kernel(const Real4<Real>* __restrict__ sx, const Real4<Real>* __restrict__ sv,
                                       const Real4<Real>* __restrict__ un, const unsigned* __restrict__ cell_start,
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
                                      const unsigned* __restrict__ cell_start, const FoamCounters* __restrict__ counters,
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

__global__ void probe_kernel() {}

// Positions in float32 for a renderer's vertex buffer (float64 solvers).
__global__ void positions_to_float(const Real3<double>* __restrict__ x, float* __restrict__ out, unsigned n) {
    const unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n) return;
    const Real3<double> xi = x[i];
    out[3 * i] = float(xi.x);
    out[3 * i + 1] = float(xi.y);
    out[3 * i + 2] = float(xi.z);
}

// --- the solver -----------------------------------------------------------------------------

template <class Real>
class CudaSolver final : public Solver {
public:
    CudaSolver(const SceneConfig& scene, const Real* positions, const Real* velocities, std::size_t n)
        : p_(make_params<Real>(scene)),
          dt_(scene.time_step),
          columns_(unsigned(make_grid_shape(scene).columns())),
          check_every_(scene.check_every > 0 ? scene.check_every : 1),
          adaptive_(scene.adaptive),
          effects_(scene.effects),
          foam_(has(scene.effects, kFoam)),
          normals_(needs_normals(scene.effects)),
          fp_(make_foam_params<Real>(scene)),
          dfsph_(scene.pressure_solver == PressureSolverKind::Dfsph) {
        std::string why;
        if (!cuda_usable(why)) throw std::runtime_error("the CUDA backend cannot run here: " + why);
        stream_.create();
        if (dfsph_) {
            body_stream_.create();
            solves_.allocate(2);
            CUDA_CHECK(cudaMemsetAsync(solves_.get(), 0, 2 * sizeof(DfsphSolveState), stream_));
        }
        int device = 0;
        CUDA_CHECK(cudaGetDevice(&device));
        CUDA_CHECK(cudaDeviceGetAttribute(&sm_count_, cudaDevAttrMultiProcessorCount, device));
        CUDA_CHECK(cudaDeviceGetAttribute(&sm_threads_, cudaDevAttrMaxThreadsPerMultiProcessor, device));
        threads_per_particle_ = threads_per_particle_setting();
        sort_setting_ = sort_setting();
        list_sort_blocks_ = unsigned((columns_ + std::size_t(kListSortBlock)) / kListSortBlock);
        listed_sort_fits_ = columns_ + std::size_t(1) <= kListedEntriesMax &&
                            list_sort_blocks_ <= resident_blocks(sort_listed_columns<Real>, kListSortBlock);
        if (sort_setting_ == SortSetting::Lists && !listed_sort_fits_)
            throw std::invalid_argument(
                columns_ + std::size_t(1) > kListedEntriesMax
                    ? "SPHCORE_SORT=lists takes grids of at most " + std::to_string(kListedEntriesMax - 1) +
                          " columns; this scene's has " + std::to_string(columns_)
                    : "SPHCORE_SORT=lists needs its " + std::to_string(list_sort_blocks_) +
                          " blocks on the device at once, and this device holds fewer");
        clock_.allocate(1);
        first_bad_.allocate(3);
        checks_.allocate();
        host_clock_ = DeviceClock<Real>{0, 0.0, 0.0, p_.dt, kLimitMax, Real(0), Real(0), p_.dt};
        cell_start_.allocate(columns_ + 1);
        column_counts_.allocate(columns_ + 1);  // the last stays 0: cell_start[columns] = n
        CUDA_CHECK(cub::DeviceScan::ExclusiveSum(nullptr, column_scan_bytes_, column_counts_.get(), cell_start_.get(),
                                                 int(columns_ + 1), stream_));
        if (has(effects_, kObstacles)) upload_boundary(make_boundary<Real>(scene, p_));
        if (foam_) {
            for (DeviceBuffer<DiffuseSlot<Real>>* b : {&diffuse_, &diffuse_moved_}) b->allocate(fp_.capacity);
            for (DeviceBuffer<unsigned>* b : {&keep_, &keep_at_}) b->allocate(fp_.capacity);
            foam_counters_.allocate(1);
            CUDA_CHECK(cudaMemset(foam_counters_.get(), 0, sizeof(FoamCounters)));
        }
        load(positions, velocities, n);
    }

    ~CudaSolver() override {
        for (const auto& [name, resource] : gl_buffers_) cudaGraphicsUnregisterResource(resource);
        drop_graphs();
    }

    // Runs in chunks of check_every steps; after each, one read of the clock and the non-finite flags.
    void step(std::int64_t n) override {
        for (std::int64_t done = 0; done < n;) {
            const std::int64_t chunk = std::min<std::int64_t>(n - done, check_every_);
            launch_steps(chunk);
            done += chunk;
        }
    }

    void advance(double duration) override {
        if (!adaptive_) {
            step(std::llround(duration / dt_));
            return;
        }
        const double t_end = host_clock_.time + duration;
        set_t_end(t_end);
        try {
            while (host_clock_.time < t_end) {
                // enough steps at the last dt; a step past t_end has dt = 0 and changes nothing
                const double left = (t_end - host_clock_.time) / double(host_clock_.dt > Real(0) ? host_clock_.dt : p_.dt);
                launch_steps(std::min<std::int64_t>(check_every_, std::max<std::int64_t>(1, std::int64_t(std::ceil(left)))));
            }
        } catch (...) {
            set_t_end(0.0);
            throw;
        }
        set_t_end(0.0);
    }

    double last_dt() const override { return double(host_clock_.dt); }
    int last_limiter() const override { return host_clock_.limiter; }

    void read(Field f, void* dst) const override {
        Real* out = static_cast<Real*>(dst);
        const std::size_t n = n_;
        if (f == Field::Positions || f == Field::Velocities) {  // id order, packed (n, 3)
            static_assert(sizeof(Real3<Real>) == 3 * sizeof(Real), "Real3 must be packed");
            CUDA_CHECK(cudaMemcpy(out, (f == Field::Positions ? x_ : v_).get(), n * sizeof(Real3<Real>),
                                  cudaMemcpyDeviceToHost));
            return;
        }
        if (f == Field::DensityWarmStart || f == Field::DivergenceWarmStart) {  // id order, between steps
            if (!dfsph_) throw std::invalid_argument(kNoDfsph);
            CUDA_CHECK(cudaMemcpy(out, (f == Field::DensityWarmStart ? kappa_id_ : kappa_v_id_).get(), n * sizeof(Real),
                                  cudaMemcpyDeviceToHost));
            return;
        }
        // densities and pressures live in cell order: scatter by the sorted ids
        std::vector<unsigned> ids(n);
        std::vector<Real> values(n);
        CUDA_CHECK(cudaMemcpy(ids.data(), sorted_ids(), n * sizeof(unsigned), cudaMemcpyDeviceToHost));
        CUDA_CHECK(cudaMemcpy(values.data(), (f == Field::Densities ? rho_ : prs_).get(), n * sizeof(Real),
                              cudaMemcpyDeviceToHost));
        for (std::size_t i = 0; i < n; ++i) out[ids[i]] = values[i];
    }

    void set_state(const void* positions, const void* velocities, std::size_t n) override {
        load(static_cast<const Real*>(positions), static_cast<const Real*>(velocities), n);
    }

    void set_warm_start(const void* kappa, const void* kappa_v) override {
        if (!dfsph_) throw std::invalid_argument(kNoDfsph);
        CUDA_CHECK(cudaMemcpy(kappa_id_.get(), kappa, n_ * sizeof(Real), cudaMemcpyHostToDevice));
        CUDA_CHECK(cudaMemcpy(kappa_v_id_.get(), kappa_v, n_ * sizeof(Real), cudaMemcpyHostToDevice));
    }
    std::pair<double, double> step_maxima() const override {
        return {double(host_clock_.v2max), double(host_clock_.a2max)};
    }
    void set_step_maxima(double v2max, double a2max) override {
        host_clock_.v2max = Real(v2max);
        host_clock_.a2max = Real(a2max);
        host_clock_.dt = adaptive_ ? step_limit(host_clock_.v2max, host_clock_.a2max, p_.dt, p_, host_clock_.limiter) : p_.dt;
        write_clock();
    }

    std::size_t n_particles() const override { return n_; }
    Precision precision() const override { return sizeof(Real) == 4 ? Precision::Float32 : Precision::Float64; }
    std::string backend() const override { return "cuda"; }
    std::string step_layout() const override {
        const std::string threads = std::to_string(wide_ ? kSumLanes : 1u) + (wide_ ? " threads" : " thread") + " a particle";
        return (warp_ ? "graph of kernels: a warp a particle (density, forces), " + threads + " (the other pair kernels)"
                      : "graph of kernels: " + threads) +
               (listed_sort_ ? "; sort in one kernel" : "; sort: scan, binning, reorder");
    }
    double time() const override {
        return adaptive_ ? host_clock_.time : clock_time_ + double(steps_ - clock_steps_) * dt_;
    }
    std::int64_t steps() const override { return steps_; }
    void set_clock(std::int64_t steps, double time) override {
        steps_ = clock_steps_ = steps;
        clock_time_ = time;
        host_clock_.steps = static_cast<unsigned long long>(steps);
        host_clock_.time = time;
        write_clock();
    }
    std::vector<std::pair<std::string, std::size_t>> memory() const override {
        const std::size_t state = (x_.size() + v_.size()) * sizeof(Real3<Real>) +
                                  (sx_.size() + sv_.size() + sn_.size() + sg_.size() + sw_.size() + su_.size()) * sizeof(Real4<Real>) +
                                  (rho_.size() + prs_.size() + k_.size() + kappa_.size() + kappa_v_.size() + kappa_id_.size() +
                                   kappa_v_id_.size()) * sizeof(Real);
        const std::size_t sort = bins_.size() * sizeof(uint2) +
                                 (sorted_ids_.size() + sorted_of_.size() + column_ids_.size()) * sizeof(unsigned) +
                                 sort_scratch_.size() + list_sync_.size() * sizeof(ListSortSync);
        const std::size_t foam = (diffuse_.size() + diffuse_moved_.size()) * sizeof(DiffuseSlot<Real>) +
                                 (keep_.size() + keep_at_.size() + counts_.size() + emit_at_.size()) * sizeof(unsigned) +
                                 potentials_.size() * sizeof(FoamPotentials<Real>) + un_.size() * sizeof(Real4<Real>) +
                                 scan_temp_.size();
        return {{"state", state}, {"sort", sort}, {"grid", (cell_start_.size() + column_counts_.size()) * sizeof(unsigned)},
                {"obstacles", bx_.size() * sizeof(Real4<Real>) + boundary_start_.size() * sizeof(unsigned)},
                {"foam", foam}};
    }

    std::size_t n_diffuse() const override { return foam_ ? read_foam_counters().alive : 0; }
    void read_diffuse(void* dst) const override {
        const std::size_t m = n_diffuse();
        static_assert(sizeof(DiffuseSlot<Real>) == Solver::kDiffuseValues * sizeof(Real), "diffuse slots are packed");
        if (m) CUDA_CHECK(cudaMemcpy(dst, diffuse_.get(), m * sizeof(DiffuseSlot<Real>), cudaMemcpyDeviceToHost));
    }
    void set_diffuse(const void* src, std::size_t m) override {
        if (!foam_) throw std::invalid_argument(kNoFoam);
        if (m > fp_.capacity)
            throw std::invalid_argument("foam: " + std::to_string(m) + " diffuse particles given, the capacity is " +
                                        std::to_string(fp_.capacity));
        if (m) CUDA_CHECK(cudaMemcpy(diffuse_.get(), src, m * sizeof(DiffuseSlot<Real>), cudaMemcpyHostToDevice));
        FoamCounters c = read_foam_counters();
        c.alive = unsigned(m);
        CUDA_CHECK(cudaMemcpy(foam_counters_.get(), &c, sizeof(c), cudaMemcpyHostToDevice));
    }
    void read_foam_potentials(void* dst) const override {
        if (!foam_) throw std::invalid_argument(kNoFoam);
        std::vector<FoamPotentials<Real>> u(n_);
        CUDA_CHECK(cudaMemcpy(u.data(), potentials_.get(), n_ * sizeof(FoamPotentials<Real>), cudaMemcpyDeviceToHost));
        Real* out = static_cast<Real*>(dst);
        for (const FoamPotentials<Real>& e : u) {
            *out++ = e.trapped_air; *out++ = e.wave_crest; *out++ = e.kinetic_energy; *out++ = Real(e.neighbours);
        }
    }
    PressureSolveStats pressure_solve_stats() const override { return stats_; }
    void write_positions_to_gl_buffer(unsigned gl_buffer) override {
        // registered once a buffer (registering costs about a millisecond a frame, measured); the
        // renderer releases it (release_gl_buffer) before it deletes or replaces the buffer
        auto found = gl_buffers_.find(gl_buffer);
        if (found == gl_buffers_.end()) {
            cudaGraphicsResource* r = nullptr;
            CUDA_CHECK(cudaGraphicsGLRegisterBuffer(&r, gl_buffer, cudaGraphicsRegisterFlagsWriteDiscard));
            found = gl_buffers_.emplace(gl_buffer, r).first;
        }
        cudaGraphicsResource* resource = found->second;
        CUDA_CHECK(cudaGraphicsMapResources(1, &resource, stream_));
        void* dst = nullptr;
        std::size_t size = 0;
        cudaError_t e = cudaGraphicsResourceGetMappedPointer(&dst, &size, resource);
        const std::size_t bytes = n_ * 3 * sizeof(float);
        if (e == cudaSuccess && size < bytes) {
            cudaGraphicsUnmapResources(1, &resource, stream_);
            throw std::invalid_argument("the OpenGL buffer holds " + std::to_string(size) + " bytes; the positions need " +
                                        std::to_string(bytes));
        }
        if (e == cudaSuccess) {
            if constexpr (sizeof(Real) == 4) {
                e = cudaMemcpyAsync(dst, x_.get(), bytes, cudaMemcpyDeviceToDevice, stream_);
            } else {
                positions_to_float<<<blocks_for(n_), kBlock, 0, stream_>>>(x_.get(), static_cast<float*>(dst), unsigned(n_));
                e = cudaGetLastError();
            }
        }
        const cudaError_t unmapped = cudaGraphicsUnmapResources(1, &resource, stream_);  // orders GL after the copy
        check_cuda(e, "the copy of the positions into the OpenGL buffer");
        check_cuda(unmapped, "cudaGraphicsUnmapResources");
    }
    void release_gl_buffer(unsigned gl_buffer) override {
        const auto found = gl_buffers_.find(gl_buffer);
        if (found == gl_buffers_.end()) return;
        cudaGraphicsResource* resource = found->second;
        gl_buffers_.erase(found);
        CUDA_CHECK(cudaGraphicsUnregisterResource(resource));
    }
    std::pair<std::uint64_t, std::uint64_t> foam_counts() const override {
        if (!foam_) return {0, 0};
        const FoamCounters c = read_foam_counters();
        return {c.emitted, c.dropped};
    }

private:
    void load(const Real* positions, const Real* velocities, std::size_t n) {
        if (n == 0) throw std::invalid_argument("the CUDA backend needs at least one particle");
        if (n >= (std::size_t(1) << 31)) throw std::invalid_argument("too many particles for the CUDA backend (at most 2^31 - 1)");
        if (n != n_) {
            drop_graphs();
            n_ = n;
            // kSumLanes threads a particle while they fit on the device at once (ParticleThreads), and
            // in small scenes, whose warps a particle fill at most 4/5 of it, the density and force
            // kernels a warp a particle (WarpParticle; measured on an H100, it ties the four threads
            // at 6,859 particles, 81% of the device, and wins below, loses above: bench/NOTES.md, log
            // 27) and, where the grid is small too, the sort in one kernel (sort_listed_columns; on
            // an H100 it wins at 1,000 and 4,096 particles, ties at 10,648 and loses at 19,683: log 28)
            const std::size_t resident = std::size_t(sm_count_) * std::size_t(sm_threads_);
            const bool small = n * kWarp * 5 <= resident * 4;
            warp_ = threads_per_particle_ ? threads_per_particle_ == kWarp : small;
            wide_ = threads_per_particle_ ? threads_per_particle_ > 1 : n * kSumLanes <= resident;
            listed_sort_ = sort_setting_ == SortSetting::BySize ? small && listed_sort_fits_
                                                                : sort_setting_ == SortSetting::Lists;
            column_ids_.allocate(listed_sort_ ? std::size_t(columns_) * kColumnSlots : 0);
            // the sort loads a list's slots four at a time, a few past its count: never uninitialised
            if (listed_sort_) CUDA_CHECK(cudaMemset(column_ids_.get(), 0, column_ids_.size() * sizeof(unsigned)));
            if (listed_sort_ && list_sync_.size() == 0) {
                list_sync_.allocate(1);
                CUDA_CHECK(cudaMemset(list_sync_.get(), 0, sizeof(ListSortSync)));
            }
            x_.allocate(n);
            v_.allocate(n);
            sx_.allocate(n);
            sv_.allocate(n);
            sn_.allocate(normals_ ? n : 0);
            for (DeviceBuffer<Real4<Real>>* b : {&sg_, &sw_, &su_}) b->allocate(dfsph_ ? n : 0);
            for (DeviceBuffer<Real>* b : {&k_, &kappa_, &kappa_v_, &kappa_id_, &kappa_v_id_}) b->allocate(dfsph_ ? n : 0);
            if (foam_) {
                potentials_.allocate(n);
                un_.allocate(n);
                CUDA_CHECK(cudaMemset(potentials_.get(), 0, n * sizeof(FoamPotentials<Real>)));
                counts_.allocate(n);
                emit_at_.allocate(n);
                std::size_t bytes_n = 0, bytes_capacity = 0;
                CUDA_CHECK(cub::DeviceScan::ExclusiveSum(nullptr, bytes_n, counts_.get(), emit_at_.get(), int(n), stream_));
                CUDA_CHECK(cub::DeviceScan::ExclusiveSum(nullptr, bytes_capacity, keep_.get(), keep_at_.get(),
                                                         int(fp_.capacity), stream_));
                scan_temp_.allocate(std::max(bytes_n, bytes_capacity));
            }
            rho_.allocate(n);
            prs_.allocate(n);
            bins_.allocate(n);
            sorted_ids_.allocate(n);
            sorted_of_.allocate(warp_ ? n : 0);
            // the sort's scratch (the binned particles, the scan's storage) also holds the neighbour
            // masks: those are written after a sort's reorder and read before the next sort
            const std::size_t mask_bytes = n * sizeof(unsigned) *
                (wide_ ? kSumLanes * ParticleThreads<kSumLanes>::kMaskWords : ParticleThreads<1>::kMaskWords);
            sort_scratch_.allocate(std::max(column_scan_offset() + column_scan_bytes_, mask_bytes));
        }
        CUDA_CHECK(cudaMemcpy(x_.get(), positions, n * sizeof(Real3<Real>), cudaMemcpyHostToDevice));
        CUDA_CHECK(cudaMemcpy(v_.get(), velocities, n * sizeof(Real3<Real>), cudaMemcpyHostToDevice));
        if (dfsph_)  // no pressure to warm-start from
            for (DeviceBuffer<Real>* b : {&kappa_id_, &kappa_v_id_}) CUDA_CHECK(cudaMemsetAsync(b->get(), 0, n * sizeof(Real), stream_));
        // the counts of a step's binning are zeroed by the reorder; these may be a last step's
        CUDA_CHECK(cudaMemsetAsync(column_counts_.get(), 0, column_counts_.size() * sizeof(unsigned), stream_));
        bin_state();
        clear_nonfinite_flags();
        initial_step_maxima(velocities, n, p_, host_clock_.v2max, host_clock_.a2max);
        host_clock_.steps = static_cast<unsigned long long>(steps_);
        host_clock_.dt = adaptive_ ? step_limit(host_clock_.v2max, host_clock_.a2max, p_.dt, p_, host_clock_.limiter) : p_.dt;
        write_clock();
        // densities and pressures of the new state, without advancing it; the sort takes up the
        // bins, so the state is binned again for the first step's sort
        enqueue_sort_and_density(false);
        bin_state();
        CUDA_CHECK(cudaStreamSynchronize(stream_));
    }

    // The keys and ranks of the state as it is (a step's last kernel bins the next state).
    void bin_state() {
        compute_keys<Real><<<blocks_for(n_), kBlock, 0, stream_>>>(x_.get(), next_bins(), unsigned(n_), p_);
        CUDA_CHECK(cudaGetLastError());
    }

    const unsigned* sorted_ids() const { return sorted_ids_.get(); }
    unsigned* masks() const { return reinterpret_cast<unsigned*>(sort_scratch_.get()); }
    // The sort's scratch: the binned particles [0, n), then the scan's storage.
    uint2* binned() const { return reinterpret_cast<uint2*>(sort_scratch_.get()); }
    std::size_t column_scan_offset() const { return (n_ * sizeof(uint2) + 255) / 256 * 256; }
    NextBins next_bins() const { return {bins_.get(), column_counts_.get(), column_ids_.get()}; }

    FoamCounters read_foam_counters() const {
        FoamCounters c{};
        CUDA_CHECK(cudaMemcpy(&c, foam_counters_.get(), sizeof(c), cudaMemcpyDeviceToHost));
        return c;
    }

    void upload_boundary(const BoundaryParticles<Real>& b) {
        std::vector<Real4<Real>> packed(b.size());
        for (std::size_t k = 0; k < b.size(); ++k) packed[k] = {b.x[k], b.y[k], b.z[k], b.psi_over_m[k]};
        bx_.allocate(packed.size());
        boundary_start_.allocate(b.cell_start.size());
        if (!packed.empty())
            CUDA_CHECK(cudaMemcpy(bx_.get(), packed.data(), packed.size() * sizeof(Real4<Real>), cudaMemcpyHostToDevice));
        CUDA_CHECK(cudaMemcpy(boundary_start_.get(), b.cell_start.data(), b.cell_start.size() * sizeof(unsigned),
                              cudaMemcpyHostToDevice));
    }

    void write_clock() {
        CUDA_CHECK(cudaMemcpy(clock_.get(), &host_clock_, sizeof(host_clock_), cudaMemcpyHostToDevice));
    }
    void set_t_end(double t_end) {
        host_clock_.t_end = t_end;
        CUDA_CHECK(cudaMemcpy(&clock_.get()->t_end, &t_end, sizeof(t_end), cudaMemcpyHostToDevice));
    }

    // `count` steps (graph replays), then the check: one gather, one synchronisation, the clock,
    // the solves and the non-finite flags read from pinned memory.
    void launch_steps(std::int64_t count) {
        if (count <= 0) return;
        constexpr int top = kGraphRungs - 1;
        for (; count >= (std::int64_t(1) << top); count -= std::int64_t(1) << top) launch_graph(top);
        for (int rung = top - 1; rung >= 0; --rung)
            if ((count >> rung) & 1) launch_graph(rung);
        launch(stream_, false, gather_step_checks<Real>, dim3(1), dim3(1), checks_.get(), clock_.get(), first_bad_.get(),
               solves_.get());
        CUDA_CHECK(cudaStreamSynchronize(stream_));
        host_clock_ = checks_.get()->clock;
        steps_ = std::int64_t(host_clock_.steps);
        if (dfsph_) read_solve_stats();
        throw_if_nonfinite();
    }

    // The graph of 2^rung steps, captured on its first use.
    void launch_graph(int rung) {
        cudaGraphExec_t& graph = step_graphs_[std::size_t(rung)];
        if (!graph) graph = capture_steps(1 << rung);
        CUDA_CHECK(cudaGraphLaunch(graph, stream_));
    }

    // The last step's solves (DfsphSolveState), as PressureSolveStats.
    void read_solve_stats() {
        const DfsphSolveState* s = checks_.get()->solves;
        const std::uint64_t n = n_;
        stats_.divergence_iterations = s[0].iterations;
        stats_.divergence_error = p_.dfsph_divergence_free ? mean_error(s[0].last_error, n) : 0.0;
        stats_.divergence_iterations_total = s[0].iterations_total;
        stats_.density_iterations = s[1].iterations;
        stats_.density_error = mean_error(s[1].last_error, n);
        stats_.density_iterations_total = s[1].iterations_total;
    }

    void clear_nonfinite_flags() {
        const unsigned long long none[3] = {kNoneBad, kNoneBad, kNoneBad};
        CUDA_CHECK(cudaMemcpy(first_bad_.get(), none, sizeof(none), cudaMemcpyHostToDevice));
    }

    void throw_if_nonfinite() {
        const unsigned long long* bad = checks_.get()->first_bad;
        int q = -1;
        for (int k = 0; k < 3; ++k)  // earliest step first; at one step density, velocity, position
            if (bad[k] != kNoneBad && (q < 0 || (bad[k] >> 32) < (bad[q] >> 32))) q = k;
        if (q < 0) return;
        clear_nonfinite_flags();
        const std::uint32_t id = std::uint32_t(bad[q] & 0xffffffffu);
        double values[3] = {0, 0, 0};
        if (q == 0) {
            std::vector<Real> rho(n_), prs(n_);
            read(Field::Densities, rho.data());
            read(Field::Pressures, prs.data());
            values[0] = double(rho[id]);
            values[1] = double(prs[id]);
        } else {
            std::vector<Real> state(n_ * 3);
            read(q == 1 ? Field::Velocities : Field::Positions, state.data());
            for (int k = 0; k < 3; ++k) values[k] = double(state[std::size_t(id) * 3 + k]);
        }
        const std::string detail = "now " + nonfinite_values(q, values) + ", at step " + std::to_string(steps_);
        throw NonFiniteError(std::int64_t(bad[q] >> 32), id, kNonFiniteQuantities[q], detail);
    }

    // The sort of the binned particles (ids ascend within a key), cell starts, reorder, density.
    void enqueue_sort_and_density(bool count_step) {
        const unsigned n = unsigned(n_);
        const SortBuffers<Real> buffers{bins_.get(), column_counts_.get(), cell_start_.get(), binned(), sorted_ids_.get(),
                                        sorted_of_.get(), x_.get(), v_.get(), sx_.get(), sv_.get(),
                                        kappa_id_.get(), kappa_v_id_.get(), kappa_.get(), kappa_v_.get()};
        if (listed_sort_) {
            launch(stream_, !dfsph_, sort_listed_columns<Real>, dim3(list_sort_blocks_), dim3(kListSortBlock), buffers,
                   column_ids_.get(), list_sync_.get(), columns_ + 1, n);
        } else {
            std::size_t scan_bytes = column_scan_bytes_;
            CUDA_CHECK(cub::DeviceScan::ExclusiveSum(sort_scratch_.get() + column_scan_offset(), scan_bytes,
                                                     column_counts_.get(), cell_start_.get(), int(columns_ + 1), stream_));
            launch_after_previous(bin_kernel<Real>, blocks_for(n), buffers, n);
            launch_after_previous(reorder_kernel<Real>, blocks_for(n), buffers, n);
        }
        if (wide_) enqueue_density<kSumLanes>(count_step);
        else enqueue_density<1>(count_step);
    }

    // (Each kernel is a template on the effects it reads: with_effects, effects.hpp, picks the
    // scene's as the step is captured.)
    template <unsigned Threads>
    void enqueue_density(bool count_step) {
        const unsigned n = unsigned(n_);
        with_effects<kObstacles>(effects_, [&](auto effects) {
            constexpr bool boundary = has(decltype(effects)::value, kObstacles);
            if (warp_) {
                const auto kernel = density_pressure_warp<Real, boundary>;
                const unsigned pair_blocks = blocks_for(std::size_t(n) * kWarp);
                launch_after_previous(kernel, pair_blocks, x_.get(), sorted_of_.get(), sx_.get(), cell_start_.get(),
                                      bx_.get(), boundary_start_.get(), sv_.get(), rho_.get(), prs_.get(), masks(), n,
                                      clock_.get(), count_step, adaptive_, p_);
            } else {
                const auto kernel = density_pressure<Real, Threads, boundary>;
                const unsigned pair_blocks = blocks_for(std::size_t(n) * Threads);
                launch_after_previous(kernel, pair_blocks, sx_.get(), cell_start_.get(), bx_.get(), boundary_start_.get(),
                                      sv_.get(), rho_.get(), prs_.get(), masks(), n, clock_.get(), count_step, adaptive_,
                                      p_);
            }
        });
    }

    // One step: the sort and density, the normals if any, then forces and integration (which also
    // write the next keys).
    void enqueue_step() {
        enqueue_sort_and_density(true);
        if (wide_) enqueue_pressure_and_forces<kSumLanes>();
        else enqueue_pressure_and_forces<1>();
        if (foam_) enqueue_foam();
    }

    // The forces and integration; with DFSPH around them its factors, solves and drift.
    template <unsigned Threads>
    void enqueue_pressure_and_forces() {
        if (!dfsph_) {
            enqueue_forces<Threads>();
            return;
        }
        const unsigned n = unsigned(n_);
        with_effects<kObstacles>(effects_, [&](auto effects) {
            launch_after_previous(dfsph_factor_kernel<Real, Threads, has(decltype(effects)::value, kObstacles)>,
                                  blocks_for(std::size_t(n) * Threads), sx_.get(), cell_start_.get(), masks(), bx_.get(),
                                  boundary_start_.get(), sg_.get(), solves_.get(), clock_.get(), n, p_);
        });
        if (p_.dfsph_divergence_free) enqueue_dfsph_solve<Threads>(DfsphSolve::Divergence, sv_.get(), kappa_v_.get());
        enqueue_forces<Threads>();  // v* into sw_, u into su_
        enqueue_dfsph_solve<Threads>(DfsphSolve::Density, sw_.get(), kappa_.get());
        with_effects<kObstacles>(effects_, [&](auto effects) {
            launch_after_previous(dfsph_drift_kernel<Real, decltype(effects)::value>, blocks_for(n), sx_.get(), sw_.get(),
                                  su_.get(), rho_.get(), kappa_.get(), kappa_v_.get(), kappa_id_.get(), kappa_v_id_.get(),
                                  prs_.get(), sorted_ids_.get(), x_.get(), v_.get(), next_bins(), clock_.get(),
                                  first_bad_.get(), n, adaptive_, p_);
        });
    }

    // One solve (dfsph.hpp) on the velocities vel, captured into the step's graph: the warm start
    // (kappa from the last step's, and an apply pass of it), a source pass, then a while node whose
    // body is an apply pass (adding k to kappa) and a source pass; each source pass sets the node's
    // condition (dfsph_source_kernel).
    template <unsigned Threads>
    void enqueue_dfsph_solve(DfsphSolve solve, Real4<Real>* vel, Real* kappa) {
        const unsigned n = unsigned(n_), blocks = blocks_for(std::size_t(n) * Threads);
        DfsphSolveState* state = solves_.get() + (solve == DfsphSolve::Density ? 1 : 0);
        cudaStreamCaptureStatus status = cudaStreamCaptureStatusNone;
        cudaGraph_t graph = nullptr;
        const cudaGraphNode_t* deps = nullptr;
        const cudaGraphEdgeData* edges = nullptr;
        std::size_t n_deps = 0;
        CUDA_CHECK(cudaStreamGetCaptureInfo(stream_, &status, nullptr, &graph, &deps, &edges, &n_deps));
        if (status != cudaStreamCaptureStatusActive) throw std::logic_error("a DFSPH solve is enqueued only into a graph");
        cudaGraphConditionalHandle go_on = 0;
        CUDA_CHECK(cudaGraphConditionalHandleCreate(&go_on, graph, 0, cudaGraphCondAssignDefault));
        const auto source = [&](cudaStream_t stream, bool warm) {
            launch(stream, false, dfsph_source_kernel<Real, Threads>, blocks, sx_.get(), vel, cell_start_.get(), masks(), sg_.get(),
                   rho_.get(), k_.get(), kappa, state, solve, warm, go_on, clock_.get(), n, p_);
        };
        source(stream_, true);
        launch(stream_, false, dfsph_apply_kernel<Real, Threads>, blocks, sx_.get(), vel, cell_start_.get(), masks(), sg_.get(),
               static_cast<const Real*>(kappa), static_cast<Real*>(nullptr), clock_.get(), n, p_);
        source(stream_, false);
        CUDA_CHECK(cudaStreamGetCaptureInfo(stream_, &status, nullptr, &graph, &deps, &edges, &n_deps));
        cudaGraphNodeParams params = {};
        params.type = cudaGraphNodeTypeConditional;
        params.conditional.handle = go_on;
        params.conditional.type = cudaGraphCondTypeWhile;
        params.conditional.size = 1;
        cudaGraphNode_t node = nullptr;
        CUDA_CHECK(cudaGraphAddNode(&node, graph, deps, edges, n_deps, &params));
        CUDA_CHECK(cudaStreamUpdateCaptureDependencies(stream_, &node, nullptr, 1, cudaStreamSetCaptureDependencies));
        cudaGraph_t body = params.conditional.phGraph_out[0];
        CUDA_CHECK(cudaStreamBeginCaptureToGraph(body_stream_, body, nullptr, nullptr, 0, cudaStreamCaptureModeThreadLocal));
        try {
            launch(body_stream_, false, dfsph_apply_kernel<Real, Threads>, blocks, sx_.get(), vel, cell_start_.get(),
                   masks(), sg_.get(), k_.get(), kappa, clock_.get(), n, p_);
            source(body_stream_, false);
        } catch (...) {
            cudaStreamEndCapture(body_stream_, &body);
            throw;
        }
        CUDA_CHECK(cudaStreamEndCapture(body_stream_, &body));
    }

    // Foam's pass (foam.hpp) on the step's start state: potentials and counts, the diffuse
    // particles moved and compacted, the new ones appended (the scans give each its slot).
    void enqueue_foam() {
        const unsigned n = unsigned(n_), capacity = fp_.capacity;
        const DeviceFluid<Real> fluid{sx_.get(), sv_.get()};
        launch_after_previous(outward_normals<Real>, blocks_for(n), sn_.get(), un_.get(), n, fp_);
        launch_after_previous(foam_potentials_kernel<Real>, blocks_for(n), sx_.get(), sv_.get(), un_.get(),
                              cell_start_.get(), sorted_ids_.get(), potentials_.get(), counts_.get(), clock_.get(), n, p_, fp_);
        launch_after_previous(advect_diffuse_kernel<Real>, blocks_for(capacity), diffuse_.get(), diffuse_moved_.get(),
                              keep_.get(), fluid, cell_start_.get(), foam_counters_.get(), clock_.get(), capacity, p_, fp_);
        std::size_t bytes = scan_temp_.size();
        CUDA_CHECK(cub::DeviceScan::ExclusiveSum(scan_temp_.get(), bytes, counts_.get(), emit_at_.get(), int(n), stream_));
        bytes = scan_temp_.size();
        CUDA_CHECK(cub::DeviceScan::ExclusiveSum(scan_temp_.get(), bytes, keep_.get(), keep_at_.get(), int(capacity),
                                                 stream_));
        launch_after_previous(compact_diffuse<Real>, blocks_for(capacity), diffuse_moved_.get(), keep_.get(),
                              keep_at_.get(), diffuse_.get(), capacity);
        launch_after_previous(emit_diffuse_kernel<Real>, blocks_for(n), fluid, sorted_ids_.get(), potentials_.get(),
                              counts_.get(), emit_at_.get(), keep_.get(), keep_at_.get(), diffuse_.get(),
                              foam_counters_.get(), clock_.get(), n, capacity, fp_);
    }

    template <unsigned Threads>
    void enqueue_forces() {
        const unsigned n = unsigned(n_);
        const unsigned pair_blocks = blocks_for(std::size_t(n) * Threads);
        if (normals_)
            launch_after_previous(surface_normals<Real, Threads>, pair_blocks, sx_.get(), sv_.get(), cell_start_.get(),
                                  masks(), sn_.get(), n, p_);
        with_effects<kAllEffects>(effects_, [&](auto effects) {
            constexpr unsigned kEffects = decltype(effects)::value;
            const auto kernel = warp_ ? forces_integrate_warp<Real, kEffects> : forces_integrate<Real, kEffects, Threads>;
            launch_after_previous(kernel, blocks_for(std::size_t(n) * (warp_ ? kWarp : Threads)), sx_.get(),
                                  sv_.get(), sn_.get(), prs_.get(), cell_start_.get(), bx_.get(), boundary_start_.get(),
                                  sorted_ids_.get(), x_.get(), v_.get(), next_bins(), sw_.get(), su_.get(), clock_.get(),
                                  first_bad_.get(), masks(), n, adaptive_, p_);
        });
    }

    // Launches kernel<<<blocks, kBlock>>> on the stream with programmatic dependent launch
    // (wait_for_previous_kernel: every kernel launched here calls it first), except with DFSPH:
    // its solves' conditional nodes take plain dependencies.
    template <class... Params, class... Args>
    void launch_after_previous(void (*kernel)(Params...), unsigned blocks, Args... args) {
        launch(stream_, !dfsph_, kernel, blocks, args...);
    }

    template <class... Params, class... Args>
    static void launch(cudaStream_t stream, bool programmatic, void (*kernel)(Params...), unsigned blocks, Args... args) {
        launch(stream, programmatic, kernel, dim3(blocks), dim3(kBlock), args...);
    }
    template <class... Params, class... Args>
    static void launch(cudaStream_t stream, bool programmatic, void (*kernel)(Params...), dim3 blocks, dim3 threads,
                       Args... args) {
        cudaLaunchConfig_t config = {};
        config.gridDim = blocks;
        config.blockDim = threads;
        config.stream = stream;
        cudaLaunchAttribute attribute = {};
        attribute.id = cudaLaunchAttributeProgrammaticStreamSerialization;
        attribute.val.programmaticStreamSerializationAllowed = 1;
        config.attrs = programmatic ? &attribute : nullptr;
        config.numAttrs = programmatic ? 1 : 0;
        check_cuda(cudaLaunchKernelEx(&config, kernel, static_cast<Params>(args)...), "cudaLaunchKernelEx");
    }

    // How many blocks of `threads` threads of `kernel` the device holds at once.
    template <class... Params>
    unsigned resident_blocks(void (*kernel)(Params...), unsigned threads) const {
        int per_sm = 0;
        CUDA_CHECK(cudaOccupancyMaxActiveBlocksPerMultiprocessor(&per_sm, kernel, int(threads), 0));
        return unsigned(per_sm) * unsigned(sm_count_);
    }

    cudaGraphExec_t capture_steps(int steps) {
        cudaGraph_t graph = nullptr;
        CUDA_CHECK(cudaStreamBeginCapture(stream_, cudaStreamCaptureModeThreadLocal));
        try {
            for (int s = 0; s < steps; ++s) enqueue_step();
        } catch (...) {
            cudaStreamEndCapture(stream_, &graph);
            if (graph) cudaGraphDestroy(graph);
            throw;
        }
        CUDA_CHECK(cudaStreamEndCapture(stream_, &graph));
        cudaGraphExec_t exec = nullptr;
        const cudaError_t e = cudaGraphInstantiate(&exec, graph, 0);
        cudaGraphDestroy(graph);
        check_cuda(e, "cudaGraphInstantiate");
        return exec;
    }

    void drop_graphs() {
        for (cudaGraphExec_t& g : step_graphs_)
            if (g) { cudaGraphExecDestroy(g); g = nullptr; }
    }

    // SPHCORE_THREADS_PER_PARTICLE (for benchmarks and tests): 1, kSumLanes or kWarp forces that layout;
    // unset, 0.
    // SPHCORE_SORT: "lists" or "scan" forces the one-kernel sort or the general one; unset, the
    // scene's size picks (load).
    enum class SortSetting { BySize, Lists, Scan };
    static SortSetting sort_setting() {
        const char* v = std::getenv("SPHCORE_SORT");
        if (!v || !*v) return SortSetting::BySize;
        const std::string s(v);
        if (s == "lists") return SortSetting::Lists;
        if (s == "scan") return SortSetting::Scan;
        throw std::invalid_argument("SPHCORE_SORT must be 'lists' (the one-kernel sort) or 'scan' (the general one), got '" +
                                    s + "'");
    }

    static unsigned threads_per_particle_setting() {
        const char* v = std::getenv("SPHCORE_THREADS_PER_PARTICLE");
        if (!v || !*v) return 0;
        const std::string s(v);
        for (const unsigned threads : {1u, kSumLanes, kWarp})
            if (s == std::to_string(threads)) return threads;
        throw std::invalid_argument("SPHCORE_THREADS_PER_PARTICLE must be 1, " + std::to_string(kSumLanes) +
                                    " (this build's sum lanes) or " + std::to_string(kWarp) + " (a warp), got '" + s + "'");
    }

    SimParams<Real> p_;
    double dt_;
    unsigned columns_;
    std::size_t column_scan_bytes_ = 0;  // the scan of the column counts: its storage
    int sm_count_ = 1, sm_threads_ = 2048;
    unsigned threads_per_particle_ = 0;  // 0: by the scene's size
    bool wide_ = true;                   // kSumLanes threads a particle, else 1
    bool warp_ = false;                  // the density and force kernels a warp a particle (and wide_)
    SortSetting sort_setting_ = SortSetting::BySize;
    unsigned list_sort_blocks_ = 0;      // the sort in one kernel's blocks (columns + 1 entries)
    bool listed_sort_fits_ = false;      // the grid suits the sort in one kernel, and the device holds its blocks
    bool listed_sort_ = false;           // the sort in one kernel (sort_listed_columns)
    std::size_t n_ = 0;
    std::int64_t steps_ = 0;
    Stream stream_;
    std::array<cudaGraphExec_t, kGraphRungs> step_graphs_{};  // of 2^k steps (launch_graph)
    std::map<unsigned, cudaGraphicsResource*> gl_buffers_;  // write_positions_to_gl_buffer's, by GL name
    DeviceBuffer<Real3<Real>> x_, v_;    // state, particle-id order
    DeviceBuffer<Real4<Real>> sx_, sv_;  // cell order; sv_.w holds 1 / rho
    DeviceBuffer<Real4<Real>> sn_;       // cell order: surface normals (surface tension only)
    DeviceBuffer<Real> rho_, prs_;       // cell order
    DeviceBuffer<uint2> bins_;           // the next sort's: by id, each particle's column and rank in it
    DeviceBuffer<unsigned> sorted_ids_;  // the id at each place of cell order
    // and each id's place, with the warp layout (density_pressure_warp); empty without it, so its
    // get() is null, which tells the sorts not to write it
    DeviceBuffer<unsigned> sorted_of_;
    DeviceBuffer<unsigned> column_counts_, cell_start_;
    // the one-kernel sort's: kColumnSlots ids a column (bin_particle); empty (null) without that sort
    DeviceBuffer<unsigned> column_ids_;
    DeviceBuffer<ListSortSync> list_sync_;    // and its blocks' totals
    DeviceBuffer<Real4<Real>> bx_;            // obstacles' boundary particles: x, y, z, Psi_b / m (sorted)
    DeviceBuffer<unsigned> boundary_start_;   // and their column starts
    // device clock (steps taken) and, by quantity, the first (step << 32 | id) gone non-finite
    static constexpr unsigned long long kNoneBad = ~0ull;
    DeviceBuffer<DeviceClock<Real>> clock_;
    DeviceBuffer<unsigned long long> first_bad_;
    PinnedHostValue<StepChecks<Real>> checks_;  // read back after each run of steps (launch_steps)
    DeviceClock<Real> host_clock_{};  // as last read back (or written)
    std::int64_t check_every_;
    bool adaptive_;
    unsigned effects_;  // the scene's mask (effects.hpp)
    std::int64_t clock_steps_ = 0;  // the clock: time = clock_time_ + (steps_ - clock_steps_) dt
    double clock_time_ = 0.0;
    DeviceBuffer<unsigned char> sort_scratch_;
    // foam (empty without it): the diffuse particles and their moved copies, whether each lives on
    // and its slot among the survivors; per fluid particle (id order) its potentials, emission
    // count and first slot among the new, and (cell order) its outward unit normal; the
    // counters, and the scans' scratch
    bool foam_;
    bool normals_;  // a normal pass: surface tension or foam
    FoamParams<Real> fp_;
    DeviceBuffer<DiffuseSlot<Real>> diffuse_, diffuse_moved_;
    DeviceBuffer<unsigned> keep_, keep_at_, counts_, emit_at_;
    DeviceBuffer<FoamPotentials<Real>> potentials_;
    DeviceBuffer<Real4<Real>> un_;  // outward unit normals (cell order)
    DeviceBuffer<FoamCounters> foam_counters_;
    DeviceBuffer<unsigned char> scan_temp_;
    // DFSPH (empty without it; cell order): (gs, alpha), the solved velocity v* and XSPH's u, the
    // source pass's k and the density and divergence solves' pressures kappa, kappa_v; both solves'
    // states; the stream that captures their loop bodies
    DeviceBuffer<Real4<Real>> sg_, sw_, su_;
    DeviceBuffer<Real> k_, kappa_, kappa_v_, kappa_id_, kappa_v_id_;  // *_id_: in id order, between steps
    DeviceBuffer<DfsphSolveState> solves_;
    Stream body_stream_;
    PressureSolveStats stats_;
    bool dfsph_;  // the scene's pressure solver is DFSPH
};

}  // namespace

bool cuda_usable(std::string& why) {
    int count = 0;
    cudaError_t e = cudaGetDeviceCount(&count);
    if (e == cudaErrorNoDevice || (e == cudaSuccess && count == 0)) {
        cudaGetLastError();
        why = "no GPU: no CUDA device is present";
        return false;
    }
    if (e != cudaSuccess) {
        cudaGetLastError();
        why = std::string("no GPU: the CUDA driver is missing or unusable (") + cudaGetErrorString(e) + ")";
        return false;
    }
    cudaFuncAttributes attr;
    e = cudaFuncGetAttributes(&attr, probe_kernel);
    if (e != cudaSuccess) {
        cudaGetLastError();
        cudaDeviceProp prop{};
        cudaGetDeviceProperties(&prop, 0);
        why = std::string("the GPU (") + prop.name + ", sm_" + std::to_string(prop.major * 10 + prop.minor) +
              ") has no kernels in this build (compiled for sm_" SPHCORE_CUDA_ARCHS "): " + cudaGetErrorString(e);
        return false;
    }
    why = "";
    return true;
}

std::string cuda_build_description() {
    return "compiled for sm_" SPHCORE_CUDA_ARCHS " with nvcc " SPHCORE_NVCC_VERSION;
}

std::string cuda_device_name() {
    std::string why;
    if (!cuda_usable(why)) return "";
    int dev = 0;
    cudaDeviceProp prop{};
    if (cudaGetDevice(&dev) != cudaSuccess || cudaGetDeviceProperties(&prop, dev) != cudaSuccess) return "";
    return prop.name;
}

std::unique_ptr<Solver> make_cuda_solver(const SceneConfig& scene, Precision precision, const void* positions,
                                         const void* velocities, std::size_t n) {
    return make_for_precision<CudaSolver>(scene, precision, positions, velocities, n);
}

}  // namespace sphcore
