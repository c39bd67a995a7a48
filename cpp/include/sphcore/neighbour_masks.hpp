// Which of a particle's candidate neighbours lie within h: recorded by the CUDA density pass, which
// tests every candidate anyway, and read back by the step's later pair kernels (surface normals,
// forces, DFSPH's), which then run their pair terms on those candidates alone (bench/NOTES.md,
// "Neighbour masks: the force pass on neighbours only").
//
// A GPU thread's record is a stream of bits, one per candidate it visits, in visit order, packed
// into at most `capacity` 32-bit words: word w of thread g is at words[w * stride + g], so that
// adjacent threads touch adjacent words. Candidates past the capacity are not recorded and read
// back as 1 (evaluate): that costs the pair kernels time, never a bit of their results, because every
// pair term is exactly 0 outside the support (kernels.hpp, in_support).
#pragma once

#include "config.hpp"

namespace sphcore {

// 32-bit word of ones in the low `count` bits (count <= 32).
SPH_HD inline unsigned low_bits(unsigned count) { return count >= 32 ? ~0u : (1u << count) - 1u; }

class NeighbourMaskWriter {
public:
    SPH_HD NeighbourMaskWriter(unsigned* words, unsigned long long stride, unsigned capacity)
        : words_(words), stride_(stride), capacity_(capacity) {}
    // Appends the low `count` bits of `bits` (count <= 32; the bits above it must be 0).
    SPH_HD void append(unsigned bits, unsigned count) {
        pending_ |= static_cast<unsigned long long>(bits) << filled_;
        filled_ += count;
        if (filled_ >= 32) {
            store(static_cast<unsigned>(pending_));
            pending_ >>= 32;
            filled_ -= 32;
        }
    }
    // Stores what is left of the last word.
    SPH_HD void finish() {
        if (filled_ > 0) store(static_cast<unsigned>(pending_));
    }

private:
    SPH_HD void store(unsigned word) {
        if (next_ < capacity_) words_[next_ * stride_] = word;
        ++next_;
    }
    unsigned* words_;
    unsigned long long stride_;
    unsigned capacity_;
    unsigned long long pending_ = 0;  // filled_ (< 32 between calls) bits not yet stored
    unsigned filled_ = 0, next_ = 0;
};

class NeighbourMaskReader {
public:
    SPH_HD NeighbourMaskReader(const unsigned* words, unsigned long long stride, unsigned capacity)
        : words_(words), stride_(stride), capacity_(capacity) {}
    // The next `count` bits of the stream (count <= 32), in the low bits; past the capacity, ones.
    SPH_HD unsigned take(unsigned count) {
        if (filled_ < count) {
            const unsigned word = next_ < capacity_ ? words_[next_ * stride_] : ~0u;
            ++next_;
            pending_ |= static_cast<unsigned long long>(word) << filled_;
            filled_ += 32;
        }
        const unsigned bits = static_cast<unsigned>(pending_) & low_bits(count);
        pending_ >>= count;
        filled_ -= count;
        return bits;
    }

private:
    const unsigned* words_;
    unsigned long long stride_;
    unsigned capacity_;
    unsigned long long pending_ = 0;
    unsigned filled_ = 0, next_ = 0;
};

}  // namespace sphcore
