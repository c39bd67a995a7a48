// The sort of each step: a counting sort of the particles by grid column (grid.hpp's sort_key),
// particles of one column in id order, as the CPU's stable sort of the id order puts them (after
// the CUDA samples' `particles`, Green 2008). So both backends sum each particle's neighbours in the
// same order.
//  - bin_particle (in the step's last kernel, or compute_keys at load): a particle's next key, and
//    its rank among its column's particles: the count of the column before its atomic increment
//    (so the ranks of a column are in no particular order);
//  - the scan of the counts (CUB): cell_start[c] = the particles in columns < c, so that empty
//    columns get the start of the next occupied one and a row of cells is one contiguous range;
//  - bin_by_column: each particle to its column's start + rank;
//  - reorder_by_column: each particle's place is its column's start + the number of its column's
//    particles of smaller id (a column holds a few: the density pass walks at least as many per
//    particle), where it is gathered; it also zeroes the counts for the next step's increments.
// (Each pair is one 8-byte uint2: one scattered store, not two.)
// Small grids sort in one kernel instead (sort_listed_columns, sort.cu), from lists of each
// column's particles that bin_particle also writes.
// A tiled grid (params.hpp, grid.hpp: starts only for occupied tiles) has no counts per column:
// bin_particle writes each particle's 64-bit key, which a radix sort (CUB; stable, so the id order
// within a key stays) orders with the ids; the sorted particles are gathered, the first of each
// tile marked, the marks scanned into slots (key order), and each sorted particle writes its
// tile's starts up to its column and, the first of a tile, the tile's slot into the hash table
// (tile_starts_kernel, sort.cu). The same order as the dense sort's and the CPU's.
// The sort moves each particle's position and velocity into cell order, and with them the values
// a pressure solver carries from one step to the next (SortCarried): no launch of their own.
#pragma once

#include <cstddef>
#include <string>

#include "device.cuh"
#include "sphcore/grid.hpp"

namespace sphcore::gpu {

// A column's list: its first ids by rank. A column holds ~2 particles in water at rest and up to 4
// in a lattice, more where the fluid is compressed (a collapsing block); each column past its
// slots costs a search of all bins (sort_listed_columns).
constexpr unsigned kColumnSlots = 16;

// Where a particle's binning goes: (key, rank) by id, the columns' counts, and with the one-kernel
// sort the columns' lists (kColumnSlots ids a column; null without); or, in a tiled grid (keys not
// null), each particle's key by id alone.
struct NextBins {
    uint2* bins;
    unsigned* counts;
    unsigned* column_ids;
    GridKey* keys;
};

// Per-particle values that a pressure solver keeps from one step to the next (DFSPH: its solves'
// warm starts), which the sort moves from id order (by_id) into cell order (sorted) with the
// state, in its own kernels: none (all null) or kSortCarried arrays. (Another value would cost the
// sort a load and a store a particle: widen this only for a solver that needs it.)
constexpr int kSortCarried = 2;
template <class Real>
struct SortCarried {
    const Real* by_id[kSortCarried];
    Real* sorted[kSortCarried];
};

// What the sort reads and writes. bins: (key, rank) by id (bin_particle's); binned: (key, id) at
// each particle's column start + rank; sorted_ids, sx, sv, carried.sorted: cell order.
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
    SortCarried<Real> carried;
};

// The sort of small grids in one kernel (sort_listed_columns, sort.cu): blocks of kListSortBlock
// threads, a thread a column, at most kListSortBlocksMax blocks (so a lane of the first warp reads
// at most 4 totals), which must all be resident at once.
constexpr unsigned kListSortBlock = 512;
constexpr unsigned kListSortBlocksMax = 128;
constexpr std::size_t kListedEntriesMax = std::size_t(kListSortBlock) * kListSortBlocksMax;  // columns + 1

// Each block's total of its last launch, tagged with the launch: block b's word is tag << 32 | its
// columns' particles, the tag the number of launches so far. Every block writes its word every
// launch, so between launches all words carry one tag, and a launch's is one more than the block's
// own word's: no block has to move it on at the end (which would put a fence and an atomic's round
// trip on the kernel's tail).
struct ListSortSync {
    unsigned long long totals[kListSortBlocksMax];
};

namespace {

// A particle's rank in column `key` (the atomic increment of its count), then its bin and, with the
// lists, its slot (record_bin): apart, so that the step's end can work while the atomic is away.
__device__ inline unsigned take_rank(unsigned key, const NextBins& next) { return atomicAdd(&next.counts[key], 1u); }
__device__ inline void record_bin(unsigned id, unsigned key, unsigned rank, const NextBins& next) {
    next.bins[id] = make_uint2(key, rank);
    if (next.column_ids && rank < kColumnSlots) next.column_ids[key * kColumnSlots + rank] = id;
}
__device__ inline void bin_particle(unsigned id, GridKey key, const NextBins& next) {
    if (next.keys) next.keys[id] = key;
    else record_bin(id, unsigned(key), take_rank(unsigned(key), next), next);
}

}  // namespace

// The sort's device memory and its launches, for a grid of `columns` columns: the bins, the
// columns' counts and starts (the grid), cell order's ids, and a scratch that holds the binned
// particles and the scan's storage during the sort and the neighbour masks between sorts. Tiled
// (grid.hpp): the keys, their sorted copy, the ids to sort, the tiles' marks and slots, the hash
// table and the occupied tiles' starts, for at most min(n, the box's tiles) tiles.
template <class Real>
class ParticleSort {
public:
    // Reads SPHCORE_SORT ("lists" or "scan" forces the one-kernel sort or the general one; unset,
    // the scene's size picks: resize); throws where the setting cannot be met (a tiled grid has
    // its own sort, and takes neither).
    ParticleSort(GridKey columns, bool tiled, int sm_count, cudaStream_t stream);

    // For n particles: the one-kernel sort where `small` (or forced), each id's place in cell order
    // where `with_sorted_of` (the warp layout), and a scratch of at least mask_bytes.
    void resize(std::size_t n, bool small, bool with_sorted_of, std::size_t mask_bytes);

    // The counts zeroed (load: they may hold a last step's binning), and the state's keys and ranks
    // (a step's last kernel bins the next state).
    void clear_counts(cudaStream_t stream);
    void bin(const Real3<Real>* x, unsigned n, const SimParams<Real>& p, cudaStream_t stream);

    // The sort of the binned particles into cell order, with the carried values.
    void enqueue(const Real3<Real>* x, const Real3<Real>* v, Real4<Real>* sx, Real4<Real>* sv,
                 const SortCarried<Real>& carried, unsigned n, cudaStream_t stream, bool programmatic);

    bool listed() const { return listed_; }
    bool tiled() const { return tiled_; }
    NextBins next_bins() const { return {bins_.get(), column_counts_.get(), column_ids_.get(), keys_.get()}; }
    CellStarts cell_start() const {
        return {cell_start_.get(), tiled_ ? tiles_.get() : nullptr, tiled_ ? unsigned(tiles_.size() - 1) : 0u};
    }
    const unsigned* sorted_ids() const { return sorted_ids_.get(); }
    const unsigned* sorted_of() const { return sorted_of_.get(); }
    unsigned* masks() const { return reinterpret_cast<unsigned*>(scratch_.get()); }
    std::size_t sort_bytes() const;
    std::size_t grid_bytes() const { return cell_start_.bytes() + column_counts_.bytes() + tiles_.bytes(); }

private:
    enum class Setting { BySize, Lists, Scan };
    static Setting setting();
    // The scratch: the binned particles [0, n), then the scan's storage.
    uint2* binned() const { return reinterpret_cast<uint2*>(scratch_.get()); }
    std::size_t scan_offset() const { return (n_ * sizeof(uint2) + 255) / 256 * 256; }

    GridKey columns_;
    bool tiled_;
    int key_bits_ = 1;                   // tiled: the keys' significant bits (the radix sort's)
    std::size_t radix_bytes_ = 0;        // tiled: the radix sort's storage, and the slots' scan's
    std::size_t slot_scan_bytes_ = 0;
    std::size_t n_ = 0;
    Setting setting_ = Setting::BySize;
    std::size_t column_scan_bytes_ = 0;  // the scan of the column counts: its storage
    unsigned list_sort_blocks_ = 0;      // the sort in one kernel's blocks (columns + 1 entries)
    bool listed_fits_ = false;           // the grid suits the sort in one kernel, and the device holds its blocks
    bool listed_ = false;                // the sort in one kernel (sort_listed_columns)
    DeviceBuffer<uint2> bins_;           // the next sort's: by id, each particle's column and rank in it
    DeviceBuffer<unsigned> sorted_ids_;  // the id at each place of cell order
    // and each id's place, with the warp layout (density_pressure_warp); empty without it, so its
    // get() is null, which tells the sorts not to write it
    DeviceBuffer<unsigned> sorted_of_;
    DeviceBuffer<unsigned> column_counts_, cell_start_;
    // the one-kernel sort's: kColumnSlots ids a column (bin_particle); empty (null) without that sort
    DeviceBuffer<unsigned> column_ids_;
    DeviceBuffer<ListSortSync> list_sync_;  // and its blocks' totals
    // tiled: the keys by id (bin_particle's) and sorted, the ids 0..n-1 (the radix sort's values),
    // each sorted place's mark (first of its tile) and its tile's slot + 1, the hash table
    DeviceBuffer<GridKey> keys_, sorted_keys_;
    DeviceBuffer<unsigned> ids_, heads_, slots_;
    DeviceBuffer<TileEntry> tiles_;
    DeviceBuffer<unsigned char> scratch_;
};

// The exclusive sum of count counts into out, on the stream (CUB's device scan: with temp null, its
// storage's size into bytes). The sort's and foam's scans share this one instantiation.
void exclusive_sum(void* temp, std::size_t& bytes, unsigned* in, unsigned* out, int count, cudaStream_t stream);

}  // namespace sphcore::gpu
