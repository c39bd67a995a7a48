// Which of a particle's candidate neighbours lie within h: recorded by the CUDA density pass, which
// tests every candidate anyway, as lists of their sorted indices, and read back by the step's later
// pair kernels (surface normals, forces, DFSPH's), which then loop over those alone, with no rows
// to set up and no lockstep over candidates outside h (bench/NOTES.md, log 15).
//
// A GPU thread keeps one list for each of the Partials partial sums it holds (grid.hpp's order: a
// partial's neighbours in increasing sorted index j), of Slots - 1 entries at most. Thread g of
// `threads` keeps partial k's entry c at entries[(k * Slots + c) * threads + g], so that threads
// at the same entry touch adjacent words, and its count at counts[k * threads + g]. A list that
// overflows goes on writing into its last slot (so appending needs no branch) and is stored as
// overfull (count Slots): its thread then walks all its candidates instead (NeighbourListReader::
// complete), which costs time, never a bit of a result, because every pair term is exactly 0
// outside the support (kernels.hpp, in_support).
#pragma once

#include "config.hpp"

namespace sphcore {

// The lists of `threads` threads: kept in device memory between the density pass and the next sort.
struct NeighbourLists {
    unsigned* entries;
    unsigned char* counts;
    unsigned long long threads;
};

template <unsigned Partials, unsigned Slots>
class NeighbourListWriter {
    static_assert(Slots >= 2 && Slots <= 255, "a count is a byte, and a list needs a slot besides its spare");

public:
    SPH_HD NeighbourListWriter(NeighbourLists lists, unsigned long long thread) : lists_(lists), thread_(thread) {}
    // Appends neighbour j to partial k's list.
    SPH_HD void append(unsigned k, unsigned j) {
        const unsigned c = count_[k] < Slots - 1 ? count_[k] : Slots - 1;
        lists_.entries[(k * Slots + c) * lists_.threads + thread_] = j;
        ++count_[k];
    }
    // Stores the counts (Slots for an overfull list).
    SPH_HD void finish() const {
        for (unsigned k = 0; k < Partials; ++k)
            lists_.counts[k * lists_.threads + thread_] = static_cast<unsigned char>(count_[k] < Slots ? count_[k] : Slots);
    }

private:
    NeighbourLists lists_;
    unsigned long long thread_;
    unsigned count_[Partials] = {};
};

template <unsigned Partials, unsigned Slots>
class NeighbourListReader {
public:
    SPH_HD NeighbourListReader(NeighbourLists lists, unsigned long long thread) : lists_(lists), thread_(thread) {
        for (unsigned k = 0; k < Partials; ++k) count_[k] = lists.counts[k * lists.threads + thread];
    }
    // Whether every list holds all its neighbours (none overflowed).
    SPH_HD bool complete() const {
        bool all = true;
        for (unsigned k = 0; k < Partials; ++k) all = all && count_[k] < Slots;
        return all;
    }
    SPH_HD unsigned count(unsigned k) const { return count_[k]; }
    SPH_HD unsigned entry(unsigned k, unsigned c) const { return lists_.entries[(k * Slots + c) * lists_.threads + thread_]; }

private:
    NeighbourLists lists_;
    unsigned long long thread_;
    unsigned count_[Partials];
};

}  // namespace sphcore
