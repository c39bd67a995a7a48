"""A model of the GPU's neighbour loops (NumPy, no GPU): what a particle's pair loop costs in
candidates, rows and pair slots, for the grid of grid.hpp and for finer rows along y and z, with the
partials by index (before log 17) and by row (grid.hpp since log 17), with rows walked one by one
or a partial's rows as one run (logs 18, 19: the CUDA kernels' walk since).

The GPU walks, for each particle, the grid rows that come within h of it (grid.hpp,
for_each_pruned_row), each cut to the columns of its x window. With the partials by index (partial
j % 4) and one thread a particle, each row's candidates run as groups of kSumLanes slots aligned to
the sorted index, and a warp of 32 consecutive particles runs each row until its longest lane is
done (nested loops). The model counts, on a jittered lattice (the block scene's spacing h / 2):
  candidates   the particles in a lane's pruned rows (most: the largest count)
  rows         its non-empty pruned rows
  lane slots   its aligned groups x 4
  warp nested  slots a warp issues per lane with the rows in lockstep (today's loops)
  warp flat    the same if each lane ran its groups back to back (max over the warp's lanes)
and, for the force pass on the density pass's neighbour masks (NOTES, log 14), which runs a row's
neighbours (those within h) partial by partial:
  neighbours   a lane's candidates within h
  masked       iterations a warp runs per lane: for each row, the most neighbours of one partial
               that a lane of the warp has in it, summed over the rows and the partials
  wide ...     the same with four threads a particle (8 particles a warp, thread q on partial q):
               nested slots, masked slots, and the chain (a warp's iterations a particle)
and with the partials by row (log 17: row position r goes to partial r % 4), where a
thread runs each of its rows' candidates back to back:
  row nested   slots a warp issues per lane, one thread a particle (each row to its longest lane)
  row masked   the force pass's iterations on the masks, one thread a particle
  row wide chain   four threads a particle (thread q on rows q, q + 4, q + 8): a warp's iterations
  row thread most  the most candidates one of those threads has
  row wide masked  their force pass on the masks, slots a particle
and with a partial's rows walked as one run (logs 18, 19), a warp running each partial until its
lanes' longest run is done:
  run chain / run masked            one thread a particle: the density pass's iterations, and the
                                    force pass's on the masks, summed over the four partials
  run wide chain / run wide masked  four threads a particle: a warp's iterations a particle
and the force pass's walks of the masks as the kernels run them, one thread a particle:
  span masked   a loop a partial and, inside it, a loop a 32-bit word of its marks, each word run
                until the lane with the most marks in it is done (the kernels before log 24)
  pair masked   partials q and q + 2 (the fold's first round) walked as one loop over their marks,
                a warp running each pair until its lane with the most is done (log 24)
and how often that loop's warp takes a new word of marks: a lane whose word is spent takes the
next (several while they are empty) before its next mark, and the warp runs those takes apart
from the marks, so each iteration in which any lane takes costs the warp the take's instructions:
  pair takes    the warp's take iterations a particle, words of 32 candidates over the pair's run
  cut takes     the same with the words cut at the second partial's first candidate (log 30a)
  pair takes 64 the same with words of 64 candidates
and a density walk that shares a warp's candidates out evenly (one thread a particle; not built):
  shared terms  rounds of 32 terms for all the warp's candidates (their sum / 32, rounded up)
  lane adds     then each lane adds its own particle's terms in order: the most a lane has
and other orders of one thread's four partials (not built):
  pair chain    the density walk with partials q and q + 2 as one loop (the force walk's pairs)
  sorted chain  the density walk with each lane's partials taken longest first (loop k: each
                lane's k-th longest; a partial's sum keeps its order: the same bits)
  sorted pairs  the force pair walk with each lane's two pairs taken longest first

    python bench/neighbour_loops.py [--side 30] [--splits 1,2]

Results go in bench/NOTES.md (it is a model: nothing is timed, nothing is appended to RESULTS.md).
Its nested count matches the force kernel's measured instructions; its one-loop count leaves out
what such a loop costs in registers and divergence, and a kernel built on it was 11% slower (NOTES,
log 11).
"""

import argparse

import numpy as np

CELL_OVERSIZE = 1.0 + 1.0 / 1024.0  # params.hpp: cell edge = h (1 + 1/1024)
SUB_CELLS = 4                        # params.hpp: columns a cell along x
SUM_LANES = 4                        # grid.hpp: partial sums
MARGIN = 1e-3                        # grid.hpp: kPruneMargin


def lattice(side: int, spacing: float, jitter: float, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    g = np.arange(side) * spacing
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    return x + rng.uniform(-jitter, jitter, x.shape) * spacing


def take_iterations(lanes_words: list) -> int:
    """The iterations of a warp's walk of its lanes' marks (each lane's words: its marks in each, in
    order) in which some lane takes words, counted with the takes: max over the lanes of the takes
    each iteration, summed. A lane takes words until one has marks (or none is left), then does
    one mark an iteration."""
    takes = []  # per lane, the words taken at each of its iterations
    for words in lanes_words:
        lane, k, left = [], 0, 0
        while True:
            taken = 0
            while left == 0 and k < len(words):
                left, k, taken = words[k], k + 1, taken + 1
            lane.append(taken)
            if left == 0:
                break
            left -= 1
        takes.append(lane)
    longest = max(len(t) for t in takes)
    return sum(max(t[i] if i < len(t) else 0 for t in takes) for i in range(longest))


def analyse(x: np.ndarray, h: float, split: int, sum_lanes: int = SUM_LANES) -> dict:
    """Per-lane and per-warp counts for grid rows 1/split of a cell high and deep."""
    cell = h * CELL_OVERSIZE
    origin = x.min(axis=0) - 2 * h
    u = (x - origin) / cell
    nx = int(np.ceil(u.max() + 2))
    rows, cols = nx * split, nx * SUB_CELLS
    key = (np.floor(u[:, 2] * split).astype(np.int64) * rows + np.floor(u[:, 1] * split).astype(np.int64)) * cols \
        + np.floor(u[:, 0] * SUB_CELLS).astype(np.int64)
    order = np.argsort(key, kind="stable")
    us = u[order]
    start = np.searchsorted(key[order], np.arange(rows * rows * cols + 1))
    n, span = len(x), 2 * split + 1
    groups = np.zeros((n, span * span), dtype=np.int64)  # aligned groups per row position
    length = np.zeros((n, span * span), dtype=np.int64)  # candidates per row position
    near = np.zeros((n, span * span, sum_lanes), dtype=np.int64)  # neighbours per row position and partial
    marks = [[np.zeros(0, dtype=bool)] * (span * span) for _ in range(n)]  # each row's candidates: within h?
    cand = np.zeros(n)
    xs = x[order] / cell  # positions in cell units, sorted
    h2 = (h / cell) ** 2
    reach2 = (1 + MARGIN) ** 2
    for t in range(n):
        ux, uy, uz = us[t]
        cx, ry, rz = int(ux), int(uy * split), int(uz * split)
        fy, fz = uy * split - ry, uz * split - rz
        pos = -1
        for zz in range(rz - split, rz + split + 1):
            gz = max(fz + (rz - zz - 1) if zz < rz else (zz - rz) - fz if zz > rz else 0.0, 0.0) / split
            for yy in range(ry - split, ry + split + 1):
                pos += 1
                gy = max(fy + (ry - yy - 1) if yy < ry else (yy - ry) - fy if yy > ry else 0.0, 0.0) / split
                d2 = gy * gy + gz * gz
                if d2 >= reach2:
                    continue
                w = np.sqrt(reach2 - d2) + MARGIN
                lo = int(max((ux - w) * SUB_CELLS, (cx - 1) * SUB_CELLS))
                hi = int(min((ux + w) * SUB_CELLS, (cx + 2) * SUB_CELLS - 1))
                base = (zz * rows + yy) * cols
                b, e = start[base + lo], start[base + hi + 1]
                if e > b:
                    cand[t] += e - b
                    length[t, pos] = e - b
                    groups[t, pos] = (e - 1) // sum_lanes - b // sum_lanes + 1
                    within = ((xs[b:e] - xs[t]) ** 2).sum(axis=1) < h2
                    marks[t][pos] = within
                    j = np.arange(b, e)[within]
                    near[t, pos] = np.bincount(j % sum_lanes, minlength=sum_lanes)
    # lanes away from the block's faces, and whole warps of them
    inner = np.all((us > us.min(axis=0) + 2.5) & (us < us.max(axis=0) - 2.5), axis=1)
    w = np.flatnonzero(inner)
    w = w[: len(w) // 32 * 32]
    if len(w) == 0:
        raise SystemExit(f"--side {round(len(x) ** (1 / 3))}: no whole warp of particles away from the faces; "
                         "take a larger block (16 or more)")
    g = groups[w].reshape(-1, 32, groups.shape[1])
    m = near[w].reshape(-1, 32, *near.shape[1:])
    # four threads a particle: a warp holds 32 / sum_lanes particles, each row runs its aligned
    # groups one a warp iteration (thread q on partial q); per particle sum_lanes x the iterations
    g4 = groups[w].reshape(-1, 32 // sum_lanes, groups.shape[1])
    m4 = near[w].reshape(-1, 32 // sum_lanes, *near.shape[1:])
    # partials by row (row position % sum_lanes) instead of by index: a row's candidates and its
    # neighbours run back to back, unaligned; four threads a particle: thread q walks rows q, q + 4, ...
    rl = length[w].reshape(-1, 32, length.shape[1])
    rn = near[w].sum(axis=2).reshape(-1, 32, near.shape[1])
    rl4 = length[w].reshape(-1, 32 // sum_lanes, length.shape[1])
    rn4 = near[w].sum(axis=2).reshape(-1, 32 // sum_lanes, near.shape[1])
    def by_slot(a):  # a warp's iterations for each row slot s (thread q on row position q + 4 s)
        slots = -(-a.shape[-1] // sum_lanes)
        pad = np.zeros(a.shape[:-1] + (slots * sum_lanes,), dtype=a.dtype)
        pad[..., :a.shape[-1]] = a
        return pad.reshape(*a.shape[:-1], slots, sum_lanes).max(axis=(1, 3))
    # runs: partial q's rows (positions q, q + 4, ...) back to back; a warp waits for its longest
    runs = np.stack([length[w][:, q::sum_lanes].sum(axis=1) for q in range(sum_lanes)], 1)
    runs_near = np.stack([near[w].sum(axis=2)[:, q::sum_lanes].sum(axis=1) for q in range(sum_lanes)], 1)
    def run_marks(t, partials):  # the marks of lane t's runs of these partials, back to back
        return np.concatenate([marks[t][pos] for q in partials for pos in range(q, span * span, sum_lanes)])
    def words(t, q):  # marks in each 32-bit word of lane t's run q
        m = run_marks(t, [q])
        return np.add.reduceat(m, np.arange(0, len(m), 32)) if len(m) else np.zeros(0, dtype=np.int64)
    def word_marks(m, cuts, width):  # marks in each word of width candidates, words starting at each cut
        return [int(m[s:min(s + width, b)].sum()) for a, b in cuts for s in range(a, b, width)]
    span_masked = pair_masked = 0.0
    takes = {"pair takes": 0.0, "cut takes": 0.0, "pair takes 64": 0.0}
    for lanes in w.reshape(-1, 32):
        for q in range(sum_lanes):
            per_lane = [words(t, q) for t in lanes]
            most = max(len(c) for c in per_lane)
            span_masked += sum(max((c[i] if i < len(c) else 0) for c in per_lane) for i in range(most))
        half = sum_lanes // 2
        for q in range(max(half, 1)):
            pair = [q, q + half] if half else [q]
            runs_of = [(run_marks(t, pair), len(run_marks(t, pair[:1]))) for t in lanes]  # marks, second's start
            pair_masked += max(int(m.sum()) for m, _ in runs_of)
            takes["pair takes"] += take_iterations([word_marks(m, [(0, len(m))], 32) for m, _ in runs_of])
            takes["cut takes"] += take_iterations([word_marks(m, [(0, s), (s, len(m))], 32) for m, s in runs_of])
            takes["pair takes 64"] += take_iterations([word_marks(m, [(0, len(m))], 64) for m, _ in runs_of])
    warps = len(w) // 32
    return {
        "span masked": span_masked / warps,
        "pair masked": pair_masked / warps,
        **{k: v / warps for k, v in takes.items()},
        "run chain": runs.reshape(-1, 32, sum_lanes).max(axis=1).sum(axis=1).mean(),
        "pair chain": (runs[:, : sum_lanes // 2] + runs[:, sum_lanes // 2:]).reshape(-1, 32, max(sum_lanes // 2, 1))
        .max(axis=1).sum(axis=1).mean(),
        "sorted chain": np.sort(runs, axis=1).reshape(-1, 32, sum_lanes).max(axis=1).sum(axis=1).mean(),
        "sorted pairs": np.sort(runs_near[:, : sum_lanes // 2] + runs_near[:, sum_lanes // 2:], axis=1)
        .reshape(-1, 32, max(sum_lanes // 2, 1)).max(axis=1).sum(axis=1).mean(),
        "run masked": runs_near.reshape(-1, 32, sum_lanes).max(axis=1).sum(axis=1).mean(),
        "run wide chain": runs.reshape(-1, 32).max(axis=1).mean(),
        "shared terms": np.ceil(runs.reshape(-1, 32 * sum_lanes).sum(axis=1) / 32).mean(),
        "lane adds": runs.sum(axis=1).reshape(-1, 32).max(axis=1).mean(),
        "run wide masked": runs_near.reshape(-1, 32).max(axis=1).mean(),
        "candidates": cand[inner].mean(),
        "most": cand[inner].max(),
        "rows": (groups[inner] > 0).sum(axis=1).mean(),
        "lane slots": sum_lanes * groups[inner].sum(axis=1).mean(),
        "warp nested": sum_lanes * g.max(axis=1).sum(axis=1).mean(),
        "warp flat": sum_lanes * g.sum(axis=2).max(axis=1).mean(),
        "neighbours": near[inner].sum(axis=(1, 2)).mean(),
        "masked": m.max(axis=1).sum(axis=(1, 2)).mean(),
        "wide nested": sum_lanes * g4.max(axis=1).sum(axis=1).mean(),
        "wide masked": sum_lanes * m4.max(axis=(1, 3)).sum(axis=1).mean(),
        "row nested": rl.max(axis=1).sum(axis=1).mean(),
        "row masked": rn.max(axis=1).sum(axis=1).mean(),
        "wide chain": g4.max(axis=1).sum(axis=1).mean(),
        "row thread most": np.stack([length[:, q::sum_lanes].sum(axis=1) for q in range(sum_lanes)], 1)[inner].max(),
        "row wide chain": by_slot(rl4).sum(axis=1).mean(),
        "row wide masked": sum_lanes * by_slot(rn4).sum(axis=1).mean(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--side", type=int, default=30, help="particles along each edge of the block")
    ap.add_argument("--splits", default="1,2", help="rows a cell along y and z, comma-separated")
    ap.add_argument("--jitter", type=float, default=0.05, help="position jitter, in spacings")
    ap.add_argument("--sum-lanes", type=int, default=SUM_LANES, choices=(1, 2, 4, 8),
                    help="partial sums (the build setting SPHCORE_SUM_LANES)")
    args = ap.parse_args()
    h, spacing = 0.02, 0.01
    x = lattice(args.side, spacing, args.jitter)
    print(f"block of {len(x):,} particles, spacing {spacing} m, h = {h} m, jitter {args.jitter} spacing, "
          f"{args.sum_lanes} sum lanes")
    columns = ("candidates", "most", "rows", "lane slots", "warp nested", "warp flat", "neighbours", "masked",
               "wide nested", "wide masked", "row nested", "row masked", "wide chain", "row wide chain", "row thread most",
               "row wide masked", "run chain", "run masked", "run wide chain", "run wide masked", "span masked",
               "pair masked", "pair takes", "cut takes", "pair takes 64", "shared terms", "lane adds", "pair chain",
               "sorted chain", "sorted pairs")
    print("| rows a cell | " + " | ".join(columns) + " |")
    print("|---" * (len(columns) + 1) + "|")
    for split in (int(s) for s in args.splits.split(",")):
        r = analyse(x, h, split, args.sum_lanes)
        print(f"| {split} | " + " | ".join(f"{r[k]:.1f}" for k in columns) + " |")


if __name__ == "__main__":
    main()
