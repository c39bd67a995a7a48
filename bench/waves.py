"""Wave makers (issue 42): a piston and a flap in the wave_flume scene's slab at three kd from
shallow to deep, the measured wave height and length against Biesel's transfer functions and the
linear dispersion relation (sphcore.waves: the theory, the measurement and the flume's layout).

    python bench/waves.py [--backends cpu cuda] [--kd 0.5 1.2 2.5] [--makers piston flap]
                          [--particles-per-depth 20] [--set FIELD=VALUE ...] [--plan] [--no-append]

Each run (sphcore.waves.run_flume) lays the flume out for its kd (flume_layout: 0.2 m of water, the
stroke for H = min(0.1 d, 0.03 L), gauges from 2 depths before the paddle, the beach's toe far
enough for 4 steady periods at every gauge before a reflection could be back), samples the gauges
20 times a period, and measures H (twice the first harmonic's amplitude, the mean over the gauges
2 to 3 depths out) and L (from the first harmonic's phase at all gauges). --set changes a scene
field of every run as a scene file would (a TOML value; a bare word is a string), e.g.
`--set artificial_viscosity=0.05`. --plan prints each run's layout and size without running it.
The table is printed and appended to bench/RESULTS.md, one section a backend, with its device.
"""

from __future__ import annotations

import argparse
import math
import sys
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import report  # noqa: E402

import sphcore  # noqa: E402
from sphcore import geometry, waves  # noqa: E402
from sphcore.run import _positive_float as positive_float  # noqa: E402

HEADER = ["maker", "kd", "T (s)", "S (m)", "H_sph (m)", "H_theory (m)", "H err %", "L_sph (m)", "L_theory (m)",
          "L err %", "particles", "ms/step", "wall s per wave period", "backend", "device"]


def scene_changes(ap: argparse.ArgumentParser, items: list[str]) -> dict:
    changes = {}
    for item in items:
        field, eq, value = item.partition("=")
        if not eq or not field.strip():
            ap.error(f"--set takes FIELD=VALUE, got {item!r}")
        try:
            changes[field.strip()] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            changes[field.strip()] = value  # a bare word: a string
    return changes


def planned_particles(f: waves.Flume) -> int:
    """The flume's particles, from its blocks' lattices (as the scene will fill them)."""
    box, wedge = waves.flume_tables(f)["block"]
    return math.prod(box["count"]) + len(geometry.mesh_block_lattice(
        wedge["mesh"], wedge["scale"], wedge["rotation"], wedge["translation"], wedge["spacing"], "block[1].mesh"))


def plan_row(f: waves.Flume) -> list:
    h = 2 * f.spacing
    dt = 0.4 * h / math.sqrt(100 * waves.G * f.depth)  # the CFL step at c = 10 sqrt(g d), v << c
    return [f.maker, f"{f.kd:g}", f"{f.period:.3f}", f"{f.stroke:.4f}", f"{f.wave_height:.4f}", f"{f.wavelength:.3f}",
            f"{f.length:.2f}", f"{f.beach_toe:.2f}", len(f.gauges), f"{f.duration:.1f}", f"{planned_particles(f):,}",
            f"{f.duration / dt:,.0f}"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backends", nargs="+", default=["cpu"], choices=["cpu", "cuda"])
    ap.add_argument("--kd", nargs="+", type=positive_float, default=[0.5, 1.2, 2.5], help="relative depths k d")
    ap.add_argument("--makers", nargs="+", default=["piston", "flap"], choices=list(waves.HEIGHT_TO_STROKE))
    ap.add_argument("--particles-per-depth", type=int, default=20, help="particles over the water's depth (>= 4)")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a scene field changed, as in a scene file (repeatable)")
    ap.add_argument("--plan", action="store_true", help="print the runs' layouts and sizes; run nothing")
    ap.add_argument("--no-append", action="store_true", help="print only; do not append to RESULTS.md")
    args = ap.parse_args(argv)
    if args.particles_per_depth < 4:
        ap.error(f"--particles-per-depth must be >= 4, got {args.particles_per_depth}")
    changes = scene_changes(ap, args.set)
    flumes = [waves.flume_layout(kd, maker, args.particles_per_depth, **changes) for kd in args.kd for maker in args.makers]
    if args.plan:
        print(report.markdown_table(["maker", "kd", "T (s)", "S (m)", "H_theory (m)", "L_theory (m)", "flume (m)",
                                     "beach toe (m)", "gauges", "simulated s", "particles", "steps (CFL, estimate)"],
                                    [plan_row(f) for f in flumes]))
        return 0
    for backend in args.backends:
        if backend == "cuda" and not sphcore.backends()["cuda"]["usable"]:
            ap.error(f"--backends cuda: CUDA is not usable here ({sphcore.backends()['cuda']})")
    try:
        waves.flume_scene(flumes[0])
    except sphcore.SceneError as e:
        print(f"bench/waves.py: the flume's scene does not load, so nothing ran: {e}", file=sys.stderr)
        return 2
    method = ", ".join(f"{k} = {v}" for k, v in changes.items()) or "the wave_flume scene's method"
    for backend in args.backends:
        device = report.device_name(backend)
        rows = []
        for f in flumes:
            r = waves.run_flume(f, backend=backend)
            rows.append([f.maker, f"{f.kd:g}", f"{f.period:.3f}", f"{f.stroke:.4f}", f"{r['H']:.5f}",
                         f"{r['H_theory']:.5f}", f"{100 * (r['H'] / r['H_theory'] - 1):+.1f}", f"{r['L']:.4f}",
                         f"{r['L_theory']:.4f}", f"{100 * (r['L'] / r['L_theory'] - 1):+.1f}", f"{r['particles']:,}",
                         f"{r['ms_per_step']:.2f}", f"{r['wall_s_per_period']:.2f}", r["backend"], device])
            print(report.markdown_table(HEADER, rows[-1:]), flush=True)
        table = report.markdown_table(HEADER, rows)
        note = (f"{method}; {args.particles_per_depth} particles over the 0.2 m depth (h = 2 spacings), slab "
                f"{waves.SLAB_SPACINGS} spacings thick, 1:{waves.BEACH_SLOPE:g} beach. H: twice the first harmonic at the "
                f"paddle's period (least squares over 4 steady periods), the mean of the gauges 2 to 3 depths out; L: from "
                f"its phase at every gauge. Theory: Biesel's H / S and omega^2 = g k tanh kd (sphcore.waves).")
        print(table)
        print(note)
        if not args.no_append:
            report.append_results("Wave makers: piston and flap against Biesel (bench/waves.py)", device, table, notes=note)
    return 0


if __name__ == "__main__":
    sys.exit(main())
