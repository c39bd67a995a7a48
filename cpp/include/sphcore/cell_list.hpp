// The host's cell list (grid.hpp's CellStarts, in either layout): the stable counting sort of n
// particles by their keys, which the CPU backend runs each step and the boundary particles
// (boundary.hpp) and the grid probes (probe.cpp) run once. The order it gives is (key, index), as
// the GPU's sorts give (cuda/sort.cuh), in both layouts.
//  - dense: a count per column of the box, their scan, then each index to its column's next place;
//  - tiled: each particle's tile into the hash table (a tile seen first takes the next free entry
//    along its probe sequence), the occupied tiles sorted, their slots (key order) written into the
//    table, then the same counting sort by compact key slot kTileColumns + place in tile, which
//    orders like the key: the same order, from starts of m kTileColumns + 1 entries.
#pragma once

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "grid.hpp"

namespace sphcore {

// Whether a grid keeps its starts tiled (params.hpp: the two layouts): beyond kMaxDenseGridCells,
// or as SPHCORE_GRID says.
inline bool grid_is_tiled(const GridShape& g) {
    const char* v = std::getenv("SPHCORE_GRID");
    const std::string setting = v ? v : "";
    if (setting.empty()) return g.cells() > kMaxDenseGridCells;
    if (setting == "tiled") return true;
    if (setting == "dense") {
        if (g.cells() > kMaxDenseGridCells)
            throw std::invalid_argument("SPHCORE_GRID=dense takes grids of at most " + std::to_string(kMaxDenseGridCells) +
                                        " cells; this scene's has " + std::to_string(g.cells()));
        return false;
    }
    throw std::invalid_argument("SPHCORE_GRID must be 'dense' or 'tiled', got '" + setting + "'");
}

// Hash table entries for up to `tiles` occupied tiles: a power of two at least twice as many.
inline std::size_t tile_table_size(std::size_t tiles) {
    std::size_t size = 2;
    while (size < 2 * tiles) size *= 2;
    return size;
}

class CellList {
public:
    CellList() = default;
    CellList(const GridShape& g, bool tiled) : tiled_(tiled), columns_(GridKey(g.columns())) {
        if (!tiled_) start_.assign(std::size_t(columns_) + 1, 0u);
    }

    bool tiled() const { return tiled_; }
    CellStarts view() const {
        return CellStarts{start_.data(), tiled_ ? table_.data() : nullptr, tiled_ ? unsigned(table_.size() - 1) : 0u};
    }

    // Sorts indices 0..n-1 by (keys[i], i) into order (n entries), and keeps the starts.
    void build(const GridKey* keys, std::size_t n, std::uint32_t* order) {
        if (!tiled_) {
            std::fill(start_.begin(), start_.end(), 0u);
            for (std::size_t i = 0; i < n; ++i) ++start_[std::size_t(keys[i]) + 1];
            scan_and_place([&](std::size_t i) { return std::size_t(keys[i]); }, n, order);
            return;
        }
        // tiles: their table entries, first seen (a particle's tile is mostly its predecessor's)
        const GridKey tiles_in_box = (columns_ + kTileColumns - 1) >> kTileColumnBits;
        table_.assign(tile_table_size(std::size_t(std::min<GridKey>(GridKey(n), tiles_in_box))), TileEntry{kNoTile, 0});
        const unsigned mask = unsigned(table_.size() - 1);
        entry_of_.resize(n);
        occupied_.clear();
        GridKey last_tile = kNoTile;
        unsigned last_entry = 0;
        for (std::size_t i = 0; i < n; ++i) {
            const GridKey tile = keys[i] >> kTileColumnBits;
            if (tile != last_tile) {
                unsigned e = tile_hash(tile, mask);
                while (table_[e].tile != tile && table_[e].tile != kNoTile) e = (e + 1) & mask;
                if (table_[e].tile == kNoTile) {
                    table_[e].tile = tile;
                    occupied_.push_back({tile, e});
                }
                last_tile = tile;
                last_entry = e;
            }
            entry_of_[i] = last_entry;
        }
        std::sort(occupied_.begin(), occupied_.end());
        tile_of_slot_.resize(occupied_.size());
        for (std::size_t s = 0; s < occupied_.size(); ++s) {
            table_[occupied_[s].second].slot = s;
            tile_of_slot_[s] = occupied_[s].first;
        }
        start_.assign(occupied_.size() * kTileColumns + 1, 0u);
        const auto compact = [&](std::size_t i) {
            return std::size_t(table_[entry_of_[i]].slot) * kTileColumns + std::size_t(keys[i] & (kTileColumns - 1));
        };
        for (std::size_t i = 0; i < n; ++i) ++start_[compact(i) + 1];
        scan_and_place(compact, n, order);
    }

    // Calls cell(cx, cy, cz, begin, end) for each cell that holds particles ([begin, end) sorted), in
    // parallel with OpenMP where called from outside a parallel region.
    template <class Real, class CellFn>
    void for_each_occupied_cell(const SimParams<Real>& p, CellFn&& cell) const {
        const unsigned* start = start_.data();
        if (!tiled_) {
            const std::int64_t cells = std::int64_t(p.nx) * p.ny * p.nz;
            const int nx = p.nx, ny = p.ny;
#pragma omp parallel for schedule(dynamic, 64)
            for (std::int64_t c = 0; c < cells; ++c) {
                const int cx = int(c % nx), cy = int((c / nx) % ny), cz = int(c / (std::int64_t(nx) * ny));
                const std::size_t column = std::size_t(row_base(cy, cz, p)) + std::size_t(cx * kSubCells);
                const unsigned s = start[column], e = start[column + kSubCells];
                if (s != e) cell(cx, cy, cz, s, e);
            }
            return;
        }
        const std::int64_t cells = std::int64_t(tile_of_slot_.size()) * kTileCells;
        const GridKey* tile_of_slot = tile_of_slot_.data();
        const GridKey columns = columns_;
#pragma omp parallel for schedule(dynamic, 64)
        for (std::int64_t c = 0; c < cells; ++c) {
            const std::size_t slot = std::size_t(c) / kTileCells, place = std::size_t(c) % kTileCells * kSubCells;
            const std::size_t at = slot * kTileColumns + place;
            const unsigned s = start[at], e = start[at + kSubCells];
            if (s == e) continue;
            const GridKey key = (tile_of_slot[slot] << kTileColumnBits) + place;  // < columns: it holds particles
            if (key >= columns) continue;
            int cx, cy, cz;
            cell_of_key(key, p, cx, cy, cz);
            cell(cx, cy, cz, s, e);
        }
    }

    // The occupied tiles in slot order (tiled; empty when dense).
    const std::vector<GridKey>& tiles() const { return tile_of_slot_; }
    const std::vector<unsigned>& starts() const { return start_; }
    const std::vector<TileEntry>& table() const { return table_; }
    std::size_t bytes() const {
        return (start_.size() + fill_.size() + entry_of_.size()) * sizeof(unsigned) + table_.size() * sizeof(TileEntry) +
               tile_of_slot_.size() * sizeof(GridKey) + occupied_.capacity() * sizeof(occupied_[0]);
    }

private:
    // The counts in start_ (shifted by one) into starts, then each index to its place: stable.
    template <class Compact>
    void scan_and_place(Compact&& compact, std::size_t n, std::uint32_t* order) {
        for (std::size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
        fill_.assign(start_.begin(), start_.end() - 1);
        for (std::size_t i = 0; i < n; ++i) order[fill_[compact(i)]++] = std::uint32_t(i);
    }

    bool tiled_ = false;
    GridKey columns_ = 0;
    std::vector<unsigned> start_, fill_;
    std::vector<TileEntry> table_;
    std::vector<unsigned> entry_of_;                        // each particle's tile's table entry
    std::vector<std::pair<GridKey, unsigned>> occupied_;    // (tile, entry), then sorted
    std::vector<GridKey> tile_of_slot_;
};

}  // namespace sphcore
