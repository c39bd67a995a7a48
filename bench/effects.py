"""What each effect costs: ms/step of the water block with no pair effect, with each effect alone,
with all of them, and with each effect listed but its coefficient set to 0 (which still runs its
code: the price of the effect itself). Left out must be as fast as absent: "none" is the solver
compiled without the terms (sphcore/scene.py: effects).

    python bench/effects.py [--backends cpu,cuda] [--cpu-size 100000] [--cuda-size 1000000] [--no-append]
                            [--variant LABEL ...]

All timings of one backend come from the same run, interleaved (each variant timed in turn, the
round repeated), so drift of the machine falls on all of them alike.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import report  # noqa: E402
from backends import block_scene, time_steps  # noqa: E402

import sphcore  # noqa: E402
from sphcore.scene import EFFECTS, Foam  # noqa: E402

# each effect's parameter as priced (the scene's parameters of the others are off); obstacles: a
# box standing on the floor in the tank's empty half, in the way of the collapsing block; foam:
# its defaults (the collapse emits)
PRICED = {"viscosity": 3.5, "artificial_viscosity": 0.05, "xsph": 0.5, "surface_tension": 0.5, "obstacles": "box",
          "foam": Foam()}
# each listed but off: its coefficient 0 (foam: no emission, but its potentials pass still runs)
LISTED_OFF = {**{e: EFFECTS[e][1] for e in PRICED}, "foam": Foam(trapped_air_rate=0.0, wave_crest_rate=0.0)}
# (label, {effect: its parameter}): none, each alone, each listed but off, all; then the obstacle
# in the way as a triangle mesh (the same box, 12 triangles), at rest and moving (a piston's
# sinusoid along x): what a mesh body and a moving one cost over the analytic box
VARIANTS = ([("none", {})] + [(e, {e: v}) for e, v in PRICED.items()]
            + [(f"{e} listed, at 0", {e: LISTED_OFF[e]}) for e in PRICED] + [("all", dict(PRICED))]
            + [("obstacles: a mesh", {"obstacles": "mesh"}), ("obstacles: a moving mesh", {"obstacles": "moving mesh"})])
MESH_DIR = Path(tempfile.mkdtemp(prefix="sphcore_effects_"))


def in_the_way(base: sphcore.Scene, kind: str = "box") -> list[dict]:
    a = base.box_max[1] - 0.02  # the block's edge (backends.block_scene)
    lo, hi = [1.3 * a, 0.0, 0.3 * a], [1.5 * a, 0.3 * a, 0.7 * a]
    if kind == "box":
        return [dict(shape="box", min=lo, max=hi)]
    import trimesh  # only for the mesh rows

    path = MESH_DIR / "box.stl"
    trimesh.creation.box(bounds=[lo, hi]).export(path)
    mesh = dict(shape="mesh", mesh=str(path))
    if kind == "moving mesh":
        mesh["motion"] = dict(kind="sinusoid", axis=[1.0, 0.0, 0.0], amplitude=0.05 * a, period=1.0)
    return [mesh]


def measure(backend: str, n: int, seconds: float, rounds: int = 3, variants=None) -> list[list]:
    base = block_scene(n)
    sims = []
    for label, effects in VARIANTS:
        if variants is not None and label not in variants:
            continue
        params = {e: effects.get(e, EFFECTS[e][1]) for e in PRICED}
        if isinstance(params["obstacles"], str):
            params["obstacles"] = in_the_way(base, params["obstacles"])
        scene = base.replace(effects=("gravity",) + tuple(effects), **params,
                             time_stepping="adaptive")  # alpha shortens the CFL step; adaptive keeps it legal
        sim = sphcore.Solver(scene, backend=backend)
        sim.step(20)  # warm-up (CUDA: graphs captured)
        sims.append((label, sim))
    samples: dict[str, list[float]] = {label: [] for label, _ in sims}
    for _ in range(rounds):
        for label, sim in sims:
            samples[label].append(time_steps(sim, seconds / rounds)[0])
    none = float(np.median(samples["none"]))
    rows = []
    for label, sim in sims:
        ms = float(np.median(samples[label]))
        rows.append([backend, f"{sim.n_particles:,}", label, f"{ms:.4f}", f"{ms / none:.3f}",
                     f"{sim.n_particles / (ms * 1e-3):.3e}"])
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backends", default="cpu,cuda")
    ap.add_argument("--cpu-size", type=int, default=100_000)
    ap.add_argument("--cuda-size", type=int, default=1_000_000)
    ap.add_argument("--seconds", type=float, default=3.0, help="time budget per variant")
    ap.add_argument("--no-append", action="store_true", help="print only; do not append to RESULTS.md")
    ap.add_argument("--variant", action="append", metavar="LABEL",
                    help="a row to time (repeatable; default: all of them; 'none' is always timed)")
    args = ap.parse_args(argv)
    variants = None
    if args.variant:
        unknown = [v for v in args.variant if v not in dict(VARIANTS)]
        if unknown:
            ap.error(f"unknown --variant {unknown}; the rows: {'; '.join(label for label, _ in VARIANTS)}")
        variants = set(args.variant) | {"none"}
    usable = sphcore.backends()
    rows, devices = [], []
    for backend in args.backends.split(","):
        if not usable[backend]["usable"]:
            devices.append(f"{backend} not run: {usable[backend]['why']}")
            continue
        n = args.cpu_size if backend == "cpu" else args.cuda_size
        rows += measure(backend, n, args.seconds, variants=variants)
        devices.append(report.device_name(backend))
    table = report.markdown_table(
        ["backend", "particles", "effects (with gravity)", "ms/step", "vs none", "particle-steps/s"], rows)
    print(table)
    if not args.no_append:
        report.append_results("Effects: the price of each (bench/effects.py)", "; ".join(devices), table,
                              notes=f"Water block, adaptive steps, parameters {PRICED}; "
                                    "median of 3 interleaved rounds per variant.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
