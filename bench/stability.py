"""The hard-case report: every case of sphcore.hardcases on each usable backend, with steps run,
largest dt, max speed, density errors, the kinetic-energy peak against what the initial state can
release, and wall time. Cases that fail a check are reported with the check; appended to RESULTS.md.

    python bench/stability.py [--backends cpu,cuda] [--no-append]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import report  # noqa: E402

import sphcore  # noqa: E402
from sphcore import _core  # noqa: E402
from sphcore.hardcases import CASES, run_case  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backends", default="cpu,cuda")
    ap.add_argument("--no-append", action="store_true")
    args = ap.parse_args(argv)
    usable = sphcore.backends()
    backends = [b for b in args.backends.split(",") if usable[b]["usable"]]
    rows = []
    for case in CASES:
        for b in backends:
            try:
                r = run_case(case, b)
                status = "stable"
                row = [case.name, b, status, r["steps"], f"{r['largest_dt']:.3g}", f"{r['max_speed']:.3g}",
                       f"{r['mean_density_error']:.3f}", f"{r['max_density_error']:.3f}",
                       f"{r['max_kinetic_energy'] / r['energy_budget']:.3f}" if r["energy_budget"] > 0 else "-",
                       f"{r['wall_s']:.2f}"]
            except (AssertionError, sphcore.SimulationError) as e:
                row = [case.name, b, "FAILS: " + str(e).split(": ", 1)[-1], "", "", "", "", "", "", ""]
            rows.append(row)
            print(" | ".join(str(c) for c in row), flush=True)
    table = report.markdown_table(
        ["case", "backend", "status", "steps", "largest dt (s)", "max speed (m/s)", "final mean density error",
         "final max density error", "peak KE / releasable energy", "wall s"], rows)
    open_problems = "\n".join(f"- {c.name}: {c.open_problem}" for c in CASES if c.open_problem)
    notes = "Releasable energy: gravity's work down to the floor + the EOS internal energy of the initial " \
            "densities + the initial kinetic energy (sphcore/hardcases.py).\n\nOpen problems:\n" + open_problems
    devices = f"CPU: {report.cpu_name()}, {sphcore.build_info()['openmp_threads']} threads"
    if "cuda" in backends:
        devices += f"; GPU: {_core.cuda_device_name()}"
    print(table)
    if not args.no_append:
        report.append_results("bench/stability.py", devices, table, notes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
