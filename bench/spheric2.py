"""SPHERIC test 2 (Kleefsman et al. 2005): the obstacle_dam_break scene against the MARIN
experiment's measured water heights at the four gauges (sphcore/data/spheric_test2_heights.csv, from
../shared/validation/spheric_test2_kleefsman2005.csv), measured by sphcore.validation.run_spheric2.

    python bench/spheric2.py [--backend cuda|cpu] [--until 6.0] [--set FIELD=VALUE ...] [--no-append]

--set changes a field of the scene as a scene file would (a TOML value; a bare word is a string),
e.g. `--set wall_boundary=analytic --set pressure_force=monaghan`: the method against the same data.

The simulated height at a gauge is the top of the water column there: the highest particle within
one spacing of the gauge's (x, z), plus half a spacing, or 0 with none. Reported per gauge: the
time the front first wets it (height > 0.02 m), simulated and measured, and the RMS and mean height
difference over the run. Appended to bench/RESULTS.md with the run's wall time.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import report  # noqa: E402

import sphcore  # noqa: E402
from sphcore import _core, validation  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backend", default="auto")
    ap.add_argument("--until", type=float, default=6.0, help="simulated seconds (the data runs to 7.4 s)")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a scene field changed, as in a scene file (repeatable)")
    ap.add_argument("--no-append", action="store_true", help="print only; do not append to RESULTS.md")
    args = ap.parse_args(argv)
    changes = {}
    for item in args.set:
        field, eq, value = item.partition("=")
        if not eq or not field.strip():
            ap.error(f"--set takes FIELD=VALUE, got {item!r}")
        try:
            changes[field.strip()] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            changes[field.strip()] = value  # a bare word: a string
    scene = sphcore.load_scene("obstacle_dam_break")
    if changes:
        try:
            scene = scene.replace(**changes)
        except sphcore.SceneError as e:
            ap.error(f"--set: {e}")
    sample = 0.01
    r = validation.run_spheric2(scene, backend=args.backend, until=args.until, sample=sample)
    rows = [[g, f"{e['wets_at']:.3f}", f"{e['wets_at_measured']:.3f}", f"{e['rms_error']:.3f}", f"{e['mean_error']:+.3f}",
             f"{e['largest_measured']:.3f}"] for g, e in r["gauges"].items()]
    table = report.markdown_table(["gauge", "wets at, simulated (s)", "wets at, measured (s)", "RMS height error (m)",
                                   "mean error (m)", "largest measured height (m)"], rows)
    device = (f"GPU: {_core.cuda_device_name()}" if r["backend"] == "cuda"
              else f"CPU: {report.cpu_name()}, {sphcore.build_info()['openmp_threads']} threads")
    method = ", ".join(f"{k} = {v}" for k, v in changes.items()) or "the scene as it is"
    note = (f"{method}; {r['particles']:,} particles, {r['steps']:,} adaptive steps to t = {args.until:.2f} s, {r['wall_s']:.1f} s wall "
            f"({r['backend']}); heights sampled every {sample} s; the front counts as arrived at {validation.SPHERIC2_WET} m.")
    print(table)
    print(note)
    if not args.no_append:
        report.append_results("SPHERIC test 2, water heights (bench/spheric2.py)", device, table, notes=note)
    return 0


if __name__ == "__main__":
    sys.exit(main())
