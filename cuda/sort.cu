// The sort stage (sort.cuh): the counting sort's kernels (keys at load, binning, reorder), the sort
// of small grids in one kernel, and their launches.
#include <cub/block/block_scan.cuh>
#include <cub/device/device_radix_sort.cuh>
#include <cub/device/device_scan.cuh>
#include <cuda/atomic>
#include <algorithm>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <vector>

#include "sort.cuh"
#include "sphcore/cell_list.hpp"

namespace sphcore::gpu {
namespace {

// The keys and ranks of the state (at load: each step's last kernel bins the next).
template <class Real>
__global__ void compute_keys(const Real3<Real>* __restrict__ x, NextBins next, unsigned n, SimParams<Real> p) {
    const unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n) return;
    const Real3<Real> xi = x[i];
    bin_particle(i, sort_key(xi.x, xi.y, xi.z, p), next);
}

template <class Real>
__device__ inline void bin_by_column(unsigned id, const SortBuffers<Real>& b) {
    const uint2 bin = b.bins[id];
    b.binned[b.cell_start[bin.x] + bin.y] = make_uint2(bin.x, id);
}

// A particle's state as the sort moves it (id order to cell order): its id, position and velocity,
// and the values carried for the pressure solver (SortCarried). The carried values are moved one by
// one, written out (as a loop over them, the one-kernel sort's registers come out allocated
// otherwise).
static_assert(kSortCarried == 2, "gather_particle and store_particle move two carried values");
template <class Real>
struct MovedParticle {
    unsigned id;
    Real3<Real> x, v;
    Real carried[kSortCarried];
};

template <class Real>
__device__ inline MovedParticle<Real> gather_particle(unsigned id, const SortBuffers<Real>& b) {
    MovedParticle<Real> m{id, b.x[id], b.v[id], {Real(0), Real(0)}};
    if (b.carried.sorted[0]) {
        m.carried[0] = b.carried.by_id[0][id];
        m.carried[1] = b.carried.by_id[1][id];
    }
    return m;
}

// Into sorted place `place`: the id into sorted_ids, position and velocity as 4-vectors (one
// 16-byte store each), the carried values.
template <class Real>
__device__ inline void store_particle(unsigned place, const MovedParticle<Real>& m, const SortBuffers<Real>& b) {
    b.sorted_ids[place] = m.id;
    if (b.sorted_of) b.sorted_of[m.id] = place;
    b.sx[place] = {m.x.x, m.x.y, m.x.z, Real(0)};
    b.sv[place] = {m.v.x, m.v.y, m.v.z, Real(0)};
    if (b.carried.sorted[0]) {
        b.carried.sorted[0][place] = m.carried[0];
        b.carried.sorted[1][place] = m.carried[1];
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

// --- The sort of small grids in one kernel ---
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
// holds them all (listed_fits_).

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

// --- The sort of a tiled grid (sort.cuh) ---
// After the radix sort: sorted place i's particle gathered (its id is the sort's value), and its
// mark: 1 where it is the first of its tile.
template <class Real>
__global__ void gather_tiled(SortBuffers<Real> b, const GridKey* __restrict__ sorted_keys, unsigned* __restrict__ heads,
                             unsigned n) {
    wait_for_previous_kernel();
    const unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n) return;
    const GridKey tile = sorted_keys[i] >> kTileColumnBits;
    heads[i] = i == 0 || (sorted_keys[i - 1] >> kTileColumnBits) != tile ? 1u : 0u;
    place_particle(i, b.sorted_ids[i], b);
}

// The tiles' starts (grid.hpp) from the sorted keys and the marks' inclusive scan (slot + 1):
// sorted particle i writes start = i for its tile's columns after its predecessor's (from the
// tile's first, if it is the tile's first) up to its own, and, the last of its tile, i + 1 for the
// columns after its own, through the next slot's first start where it is the last particle of all
// (start[m kTileColumns] = n). So every start of the m tiles is written once. The first of a tile
// puts (tile, slot) into the hash table (linear probing, atomicCAS on the empty mark).
__global__ void tile_starts_kernel(const GridKey* __restrict__ sorted_keys, const unsigned* __restrict__ slots,
                                   TileEntry* tiles, unsigned tile_mask, unsigned* __restrict__ start, unsigned n) {
    wait_for_previous_kernel();
    const unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n) return;
    const GridKey key = sorted_keys[i], tile = key >> kTileColumnBits;
    const unsigned slot = slots[i] - 1, column = unsigned(key & (kTileColumns - 1));
    const bool head = i == 0 || (sorted_keys[i - 1] >> kTileColumnBits) != tile;
    const bool last_of_all = i + 1 == n;
    const bool tail = last_of_all || (sorted_keys[i + 1] >> kTileColumnBits) != tile;
    unsigned* tile_start = start + std::size_t(slot) * kTileColumns;
    const unsigned from = head ? 0u : unsigned(sorted_keys[i - 1] & (kTileColumns - 1)) + 1u;
    for (unsigned c = from; c <= column; ++c) tile_start[c] = i;
    if (tail)
        for (unsigned c = column + 1; c < unsigned(kTileColumns) + (last_of_all ? 1u : 0u); ++c) tile_start[c] = i + 1;
    if (head) {
        unsigned e = tile_hash(tile, tile_mask);
        static_assert(sizeof(GridKey) == sizeof(unsigned long long), "the table's tiles are 64-bit words");
        while (atomicCAS(reinterpret_cast<unsigned long long*>(&tiles[e].tile), static_cast<unsigned long long>(kNoTile),
                         static_cast<unsigned long long>(tile)) != static_cast<unsigned long long>(kNoTile))
            e = (e + 1) & tile_mask;
        tiles[e].slot = slot;
    }
}

}  // namespace

void exclusive_sum(void* temp, std::size_t& bytes, unsigned* in, unsigned* out, int count, cudaStream_t stream) {
    CUDA_CHECK(cub::DeviceScan::ExclusiveSum(temp, bytes, in, out, count, stream));
}

template <class Real>
typename ParticleSort<Real>::Setting ParticleSort<Real>::setting() {
    const char* v = std::getenv("SPHCORE_SORT");
    if (!v || !*v) return Setting::BySize;
    const std::string s(v);
    if (s == "lists") return Setting::Lists;
    if (s == "scan") return Setting::Scan;
    throw std::invalid_argument("SPHCORE_SORT must be 'lists' (the one-kernel sort) or 'scan' (the general one), got '" +
                                s + "'");
}

template <class Real>
ParticleSort<Real>::ParticleSort(GridKey columns, bool tiled, int sm_count, cudaStream_t stream)
    : columns_(columns), tiled_(tiled) {
    setting_ = setting();
    if (tiled_) {
        if (setting_ != Setting::BySize)
            throw std::invalid_argument("SPHCORE_SORT sets the sort of a dense grid; this scene's grid is tiled (" +
                                        std::to_string(columns_ / kSubCells) + " cells): unset it");
        while (key_bits_ < 64 && (columns_ - 1) >> key_bits_) ++key_bits_;
        return;
    }
    list_sort_blocks_ = unsigned((columns_ + std::size_t(kListSortBlock)) / kListSortBlock);
    listed_fits_ = columns_ + std::size_t(1) <= kListedEntriesMax &&
                   list_sort_blocks_ <= resident_blocks(sort_listed_columns<Real>, kListSortBlock, sm_count);
    if (setting_ == Setting::Lists && !listed_fits_)
        throw std::invalid_argument(
            columns_ + std::size_t(1) > kListedEntriesMax
                ? "SPHCORE_SORT=lists takes grids of at most " + std::to_string(kListedEntriesMax - 1) +
                      " columns; this scene's has " + std::to_string(columns_)
                : "SPHCORE_SORT=lists needs its " + std::to_string(list_sort_blocks_) +
                      " blocks on the device at once, and this device holds fewer");
    cell_start_.allocate(columns_ + 1);
    column_counts_.allocate(columns_ + 1);  // the last stays 0: cell_start[columns] = n
    exclusive_sum(nullptr, column_scan_bytes_, column_counts_.get(), cell_start_.get(), int(columns_ + 1), stream);
}

template <class Real>
void ParticleSort<Real>::resize(std::size_t n, bool small, bool with_sorted_of, std::size_t mask_bytes) {
    n_ = n;
    bins_.allocate(tiled_ ? 0 : n);
    sorted_ids_.allocate(n);
    sorted_of_.allocate(with_sorted_of ? n : 0);
    if (tiled_) {
        const GridKey box_tiles = (columns_ + kTileColumns - 1) >> kTileColumnBits;
        const std::size_t most_tiles = std::size_t(std::min<GridKey>(GridKey(n), box_tiles));
        keys_.allocate(n);
        sorted_keys_.allocate(n);
        ids_.allocate(n);
        heads_.allocate(n);
        slots_.allocate(n);
        tiles_.allocate(tile_table_size(most_tiles));
        cell_start_.allocate(most_tiles * kTileColumns + 1);
        std::vector<unsigned> ids(n);
        for (std::size_t i = 0; i < n; ++i) ids[i] = unsigned(i);
        CUDA_CHECK(cudaMemcpy(ids_.get(), ids.data(), n * sizeof(unsigned), cudaMemcpyHostToDevice));
        radix_bytes_ = slot_scan_bytes_ = 0;
        CUDA_CHECK(cub::DeviceRadixSort::SortPairs(nullptr, radix_bytes_, keys_.get(), sorted_keys_.get(), ids_.get(),
                                                   sorted_ids_.get(), int(n), 0, key_bits_));
        CUDA_CHECK(cub::DeviceScan::InclusiveSum(nullptr, slot_scan_bytes_, heads_.get(), slots_.get(), int(n)));
        // the sort's storage and the scan's, one after the other, in the scratch (the masks' between sorts)
        scratch_.allocate(std::max({radix_bytes_, slot_scan_bytes_, mask_bytes, std::size_t(1)}));
        return;
    }
    listed_ = setting_ == Setting::BySize ? small && listed_fits_ : setting_ == Setting::Lists;
    column_ids_.allocate(listed_ ? std::size_t(columns_) * kColumnSlots : 0);
    // the sort loads a list's slots four at a time, a few past its count: never uninitialised
    if (listed_) CUDA_CHECK(cudaMemset(column_ids_.get(), 0, column_ids_.size() * sizeof(unsigned)));
    if (listed_ && list_sync_.size() == 0) {
        list_sync_.allocate(1);
        CUDA_CHECK(cudaMemset(list_sync_.get(), 0, sizeof(ListSortSync)));
    }
    // the scratch (the binned particles, the scan's storage) also holds the neighbour masks: those
    // are written after a sort's reorder and read before the next sort
    scratch_.allocate(std::max(scan_offset() + column_scan_bytes_, mask_bytes));
}

template <class Real>
std::size_t ParticleSort<Real>::sort_bytes() const {
    return bins_.bytes() + sorted_ids_.bytes() + sorted_of_.bytes() + column_ids_.bytes() + scratch_.bytes() +
           list_sync_.bytes() + keys_.bytes() + sorted_keys_.bytes() + ids_.bytes() + heads_.bytes() + slots_.bytes();
}

template <class Real>
void ParticleSort<Real>::clear_counts(cudaStream_t stream) {
    if (tiled_) return;  // no counts: the keys are written whole
    CUDA_CHECK(cudaMemsetAsync(column_counts_.get(), 0, column_counts_.size() * sizeof(unsigned), stream));
}

template <class Real>
void ParticleSort<Real>::bin(const Real3<Real>* x, unsigned n, const SimParams<Real>& p, cudaStream_t stream) {
    compute_keys<Real><<<blocks_for(n), kBlock, 0, stream>>>(x, next_bins(), n, p);
    CUDA_CHECK(cudaGetLastError());
}

template <class Real>
void ParticleSort<Real>::enqueue(const Real3<Real>* x, const Real3<Real>* v, Real4<Real>* sx, Real4<Real>* sv,
                                 const SortCarried<Real>& carried, unsigned n, cudaStream_t stream, bool programmatic) {
    const SortBuffers<Real> buffers{bins_.get(), column_counts_.get(), cell_start_.get(), binned(), sorted_ids_.get(),
                                    sorted_of_.get(), x, v, sx, sv, carried};
    if (tiled_) {
        CUDA_CHECK(cudaMemsetAsync(tiles_.get(), 0xff, tiles_.bytes(), stream));  // every entry kNoTile
        std::size_t bytes = radix_bytes_;
        CUDA_CHECK(cub::DeviceRadixSort::SortPairs(scratch_.get(), bytes, keys_.get(), sorted_keys_.get(), ids_.get(),
                                                   sorted_ids_.get(), int(n), 0, key_bits_, stream));
        launch(stream, programmatic, gather_tiled<Real>, blocks_for(n), buffers, sorted_keys_.get(), heads_.get(), n);
        bytes = slot_scan_bytes_;
        CUDA_CHECK(cub::DeviceScan::InclusiveSum(scratch_.get(), bytes, heads_.get(), slots_.get(), int(n), stream));
        launch(stream, programmatic, tile_starts_kernel, blocks_for(n), sorted_keys_.get(),
               static_cast<const unsigned*>(slots_.get()), tiles_.get(), unsigned(tiles_.size() - 1), cell_start_.get(), n);
    } else if (listed_) {
        launch(stream, programmatic, sort_listed_columns<Real>, dim3(list_sort_blocks_), dim3(kListSortBlock), buffers,
               column_ids_.get(), list_sync_.get(), unsigned(columns_ + 1), n);
    } else {
        std::size_t scan_bytes = column_scan_bytes_;
        exclusive_sum(scratch_.get() + scan_offset(), scan_bytes, column_counts_.get(), cell_start_.get(),
                      int(columns_ + 1), stream);
        launch(stream, programmatic, bin_kernel<Real>, blocks_for(n), buffers, n);
        launch(stream, programmatic, reorder_kernel<Real>, blocks_for(n), buffers, n);
    }
}

template class ParticleSort<float>;
template class ParticleSort<double>;

}  // namespace sphcore::gpu
