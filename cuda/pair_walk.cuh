// The neighbour walk of the pair kernels: how a particle's threads find and visit its candidates,
// in grid.hpp's order of partial sums (rows of cells pruned to the columns that can hold
// neighbours: grid.hpp, whose pruning drops only exact-zero terms), and the thread layouts that
// walk them.
//  - ParticleThreads<Threads>: Threads threads a particle (1 or kSumLanes), each with its partials'
//    runs of rows (RowRun) in registers; the density kernel records which candidates lie within h
//    (neighbour_masks.hpp), the step's later pair kernels walk only those.
//  - WarpParticle: a warp a particle, its lanes sharing the candidates of one stream of rows (the
//    density and force kernels of small scenes).
// Either way every sum runs in grid.hpp's order, with the operations of the CPU backend's loops
// (stages.hpp): the same bits on both backends and in every layout.
#pragma once

#include "device.cuh"
#include "sphcore/grid.hpp"
#include "sphcore/neighbour_masks.hpp"

namespace sphcore::gpu {
namespace {

// The 32 bits of a value that hold its sign bit, in the top bit.
__device__ inline unsigned sign_word(float v) { return __float_as_uint(v); }
__device__ inline unsigned sign_word(double v) { return unsigned(__double2hiint(v)); }

// A run of candidates: rows of the sorted arrays back to back, each in a fixed slot, so that the run
// sits in registers (an array indexed at run time would go to local memory). Place c of the run is sorted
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
    // runs each partial until its longest run is done, not each row until that row's longest is.
    // A row's slot is its place among its partial's rows (RowRun), and the set-ups come before the
    // run, together (rows found mid-loop diverge).
    using OwnRun = RowRun<kRowsPerPartial>;
    // The run of this thread's partial k (partial lane + Threads k) around the particle at frame f.
    template <class Real>
    __device__ OwnRun own_run(const RowFrame<Real>& f, unsigned k, const SimParams<Real>& p,
                              const CellStarts& cell_start) const {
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
                                              const CellStarts& cell_start, Fn&& fn) const {
        const RowFrame<Real> f = row_frame(x, y, z, p);
#pragma unroll
        for (unsigned k = 0; k < kPartials; ++k) {
            const OwnRun run = own_run(f, k, p, cell_start);
            for (unsigned c = 0; c < run.length; ++c) fn(run.candidate(c), k);
        }
    }
    // Neighbour masks (neighbour_masks.hpp): a run's candidates are recorded in spans of kMaskSpan,
    // one mask word's bits at most, bit c for the span's candidate c. kMaskWords a thread: room for
    // 160 candidates a particle with one thread, 96 for each of kSumLanes threads (its own rows),
    // above the counts of a jittered block at rest (bench/neighbour_loops.py counts them);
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
    __device__ void record_pruned_neighbours(Real x, Real y, Real z, const SimParams<Real>& p, const CellStarts& cell_start,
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
                                                     const CellStarts& cell_start, const unsigned* masks, unsigned n,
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
                                const CellStarts& cell_start) const {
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
    // span was. A thread of one partial (four threads a particle) keeps the loop a span, the faster
    // there.
    template <class Sums, class Real, class Fn>
    __device__ void for_each_marked_pair(Real x, Real y, Real z, const SimParams<Real>& p, const CellStarts& cell_start,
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

// --- A warp a particle: the density and force kernels of small scenes ---
// With kSumLanes threads a particle, a scene of a few thousand particles runs each pair kernel as
// one thread's chain of dependent steps a partial, at about one warp a scheduler: the kernel takes
// as long as that chain, not as long as the device takes to issue the work.
// Here the 32 lanes of a warp share one particle's candidates. Its stream is its partials' runs one
// after another (partial q's rows in increasing position, each in increasing sorted index: the run a
// thread of kSumLanes walks, ParticleThreads::own_run); lane l takes the stream's candidates l, l +
// 32, ..., a round of 32 at a time, each round's terms go to shared memory, and lane q < kSumLanes
// adds partial q's of them in order, with the operations every other loop runs (stages.hpp: the
// terms and their additions apart): the same bits. The costly part of a term (for the forces a
// square root and a division) runs on all lanes at once; a partial's chain keeps its additions. The
// density kernel records the masks as kSumLanes threads a particle do (lane q partial q's), so the
// step's other pair kernels (normals, DFSPH's) run in that layout, unchanged.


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
    // (grid.hpp), its particles those of columns [first, last) (column_range); first = last where it has none.
    template <class Real>
    __device__ void row_columns(Real x, Real y, Real z, const SimParams<Real>& p, GridKey& first, GridKey& last) const {
        first = last = 0;
        if (lane < kRowPositions && !pruned_row_columns(row_frame(x, y, z, p), int(lane), p, first, last)) first = last = 0;
    }
    // The stream of those rows, which every lane gathers.
    __device__ WarpStream stream(GridKey first, GridKey last, const CellStarts& cell_start) const {
        unsigned begin = 0, end = 0;
        if (first != last) column_range(cell_start, first, last, begin, end);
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
    __device__ WarpStream stream(Real x, Real y, Real z, const SimParams<Real>& p, const CellStarts& cell_start) const {
        GridKey first, last;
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

}  // namespace
}  // namespace sphcore::gpu
