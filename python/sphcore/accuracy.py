"""`python -m sphcore.accuracy`: what accuracy costs in time. Sweeps the accuracy knobs over the
validation cases (sphcore.validation) on one backend and writes, into --out:

    accuracy.csv      one row per run: case, knob, setting, error(s), wall time, steps, particles
    accuracy.md       the same as markdown tables, Pareto-optimal rows marked
    <case>.svg        error against wall time, log-log, the Pareto front drawn

and prints the cheapest setting that meets --target (the case's error measure) for each case.

Cases and their error measure: "martin_moyce", the surge front's largest error after the fitted
time shift over T <= 3, in column widths a; "hydrostatic", the bottom layer's pressure error,
relative to rho g H. Knobs: resolution, precision, time step (adaptive CFL factor, fixed steps),
stiffness (gas constant, or Tait's equation of state with c0 from a target density error), walls (the seed's, analytic, or boundary particles on them), pressure
force (the seed's, or Monaghan's full gradient), pressure solver (DFSPH, by its tolerance). `--quick` is a
small sweep for a 2-core machine (minutes); the full one is for the GPU machine.

    python -m sphcore.accuracy [--quick] [--backend auto|cpu|cuda] [--out accuracy] [--target 0.05] [--repeats 3]

Each setting runs --repeats times (the lattice, then starts jittered by 5% of a spacing): the error
is their mean, with its spread, and the wall time one run's.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from pathlib import Path

from . import validation as V
from .errors import SimulationError
from .export import atomic_write

MEASURE = {"martin_moyce": "front_error_shifted", "hydrostatic": "bottom_pressure_error"}
# further measures shown beside it in the tables
ALSO = {"martin_moyce": ("front_error", "height_error", "height_error_shifted"), "hydrostatic": ("depth_error", "profile_pressure_error")}


def sweep(quick: bool) -> list[tuple[str, str, str, dict]]:
    """(case, knob, setting label, scene-builder keyword arguments) of every run."""
    runs = []
    mm_res = (12, 16, 24, 32) if quick else (16, 24, 32, 48, 64)
    mm_base = 24 if quick else 32
    # the column's walls: analytic (settled behind the gate, the seed's walls leave the 4-deep slab
    # at 0.6 of its height: validation.settle_behind_gate), unless a row says otherwise
    analytic = {"wall_boundary": "analytic"}
    for n in mm_res:
        runs.append(("martin_moyce", "resolution", f"{n} across", {"particles_per_width": n, **analytic}))
    for precision in ("float64",):
        runs.append(("martin_moyce", "precision", precision,
                     {"particles_per_width": mm_base, "precision": precision, **analytic}))
    for cfl in (0.2, 0.8):
        runs.append(("martin_moyce", "time step", f"adaptive, cfl {cfl}",
                     {"particles_per_width": mm_base, "cfl_factor": cfl, **analytic}))
    spacing = V.MARTIN_MOYCE_A / mm_base
    for factor in (0.2, 0.35):  # of h / c, inside the CFL limit 0.4 h / (c (1 + 1.2 alpha))
        dt = factor * 2 * spacing / (math.sqrt(112.0) * (1 + 1.2 * 0.05))
        runs.append(("martin_moyce", "time step", f"fixed {dt:.2e} s",
                     {"particles_per_width": mm_base, "time_stepping": "fixed", "time_step": dt, **analytic}))
    for k in (56.0, 448.0):
        runs.append(("martin_moyce", "stiffness", f"gas constant {k:g}",
                     {"particles_per_width": mm_base, "gas_constant": k, **analytic}))
    for n in mm_res:
        runs.append(("martin_moyce", "walls", f"{n} across, seed walls", {"particles_per_width": n, "wall_boundary": "seed"}))
    # Tait: c0 = v_max / sqrt(eta) for a density error eta, v_max = sqrt(2 g a) (the column's fall)
    for eta in (0.01, 0.003):
        c0 = math.sqrt(2 * 9.81 * V.MARTIN_MOYCE_A) / math.sqrt(eta)
        runs.append(("martin_moyce", "stiffness", f"Tait, c0 {c0:.1f} m/s ({eta:.1%} density error)",
                     {"particles_per_width": mm_base, "equation_of_state": "tait", "sound_speed": c0, **analytic}))
    for walls in ("seed", "analytic"):
        runs.append(("martin_moyce", "pressure force", f"{mm_base} across, monaghan, {walls} walls",
                     {"particles_per_width": mm_base, "pressure_force": "monaghan", "wall_boundary": walls}))
    dfsph_tolerances = (1e-2, 1e-3, 1e-4)
    for tol in dfsph_tolerances:
        runs.append(("martin_moyce", "pressure solver", f"{mm_base} across, DFSPH, tolerance {tol:g}, analytic walls",
                     {"particles_per_width": mm_base, **dfsph_setting(tol)}))
    hs_res = (10, 20) if quick else (10, 20, 30, 40)
    for n in hs_res:
        runs.append(("hydrostatic", "pressure force", f"{n} deep, monaghan, analytic walls",
                     {"particles_per_depth": n, "pressure_force": "monaghan", "wall_boundary": "analytic"}))
        c0 = math.sqrt(2 * 9.81 * V.HYDROSTATIC_DEPTH) / math.sqrt(0.01)  # 1% density error
        runs.append(("hydrostatic", "stiffness", f"{n} deep, monaghan, analytic walls, Tait c0 {c0:.1f} m/s",
                     {"particles_per_depth": n, "pressure_force": "monaghan", "wall_boundary": "analytic",
                      "equation_of_state": "tait", "sound_speed": c0}))
        runs.append(("hydrostatic", "resolution", f"{n} deep", {"particles_per_depth": n}))
        # the quick sweep's deeper tank leaves the tightest tolerance out: its two rows were 195 of
        # the sweep's 660 s on 2 cores (2026-12-20); the shallow tank and the full sweep keep it
        tolerances = dfsph_tolerances[:-1] if quick and n != hs_res[0] else dfsph_tolerances
        for tol in tolerances:
            runs.append(("hydrostatic", "pressure solver", f"{n} deep, DFSPH, tolerance {tol:g}, analytic walls",
                         {"particles_per_depth": n, **dfsph_setting(tol)}))
        if tolerances[-1] == dfsph_tolerances[-1]:
            # what the divergence solve's recompression (dfsph.recompression, 0.03) changes: none of it
            tight = dfsph_setting(dfsph_tolerances[-1])
            runs.append(("hydrostatic", "pressure solver",
                         f"{n} deep, DFSPH, tolerance {dfsph_tolerances[-1]:g}, analytic walls, no recompression",
                         {"particles_per_depth": n, **tight, "dfsph": {**tight["dfsph"], "recompression": 0.0}}))
        s = V.HYDROSTATIC_DEPTH / n
        runs.append(("hydrostatic", "walls", f"{n} deep, analytic walls", {"particles_per_depth": n, "wall_boundary": "analytic"}))
        runs.append(("hydrostatic", "walls", f"{n} deep, wall particles",
                     {"particles_per_depth": n, "wall_boundary": "particles",
                      "block": [dict(min=[s] * 3, count=[n // 2 - 1, n, n // 2 - 1], spacing=s)]}))
    return runs


# Repeats of a setting: the lattice jittered by this fraction of a spacing, one seed each (a single
# run's front error follows the break-up of the tongue; the mean over starts is the setting's).
JITTER = 0.05


def dfsph_setting(tolerance: float) -> dict:
    """The sweep's DFSPH knobs at one tolerance (both solves'), with analytic walls; no speed of
    sound in DFSPH's CFL limit, so its steps may be much longer (time_step is the largest)."""
    return {"pressure_solver": "dfsph", "wall_boundary": "analytic", "time_step": 0.004,
            "dfsph": {"density_tolerance": tolerance, "divergence_tolerance": tolerance}}


def starting(kwargs: dict, seed: int) -> dict:
    """A setting's scene fields for start `seed`: 0 the lattice, else jittered by JITTER."""
    return {**kwargs, "jitter": JITTER, "seed": seed} if seed else kwargs


def run_once(case: str, kwargs: dict, backend: str, seed: int) -> dict:
    kwargs = starting(kwargs, seed)
    if case == "martin_moyce":
        return V.run_martin_moyce(V.martin_moyce_scene(**kwargs), backend=backend)
    return V.run_hydrostatic(V.hydrostatic_scene(**kwargs), backend=backend)


def run(case: str, kwargs: dict, backend: str, repeats: int) -> dict:
    """The setting's measures averaged over `repeats` starts (the lattice, then jittered ones), its
    error (the case's measure, as a magnitude) with their spread (standard deviation), and the
    wall time of one run. A setting whose run goes non-finite from any start is a result too: its
    error is infinite and `non_finite` says how many starts failed, and how the first did."""
    runs, failures = [], []
    for seed in range(repeats):
        try:
            runs.append(run_once(case, kwargs, backend, seed))
        except SimulationError as e:
            failures.append(str(e))
    if failures:
        scene = (V.martin_moyce_scene if case == "martin_moyce" else V.hydrostatic_scene)(**kwargs)
        return {"error": math.inf, "error_spread": 0.0, "repeats": repeats, "wall_s": math.nan, "steps": math.nan,
                "particles": scene.n_particles, **{k: math.nan for k in ALSO[case]},
                "non_finite": f"{len(failures)} of {repeats} starts: {failures[0]}"}
    numbers = [k for k, v in runs[0].items() if isinstance(v, (int, float))]
    out = {k: sum(r[k] for r in runs) / repeats for k in numbers}
    errors = [abs(r[MEASURE[case]]) for r in runs]
    out["error"] = sum(errors) / repeats
    out["error_spread"] = math.sqrt(sum((e - out["error"]) ** 2 for e in errors) / max(repeats - 1, 1))
    out["repeats"] = repeats
    return out


def pareto(rows: list[dict]) -> set[int]:
    """Indices of the rows no other row beats in both wall time and error."""
    front, best = set(), math.inf
    finite = [i for i in range(len(rows)) if math.isfinite(rows[i]["error"])]
    for i in sorted(finite, key=lambda i: (rows[i]["wall_s"], rows[i]["error"])):
        if rows[i]["error"] < best:
            front.add(i)
            best = rows[i]["error"]
    return front


def svg_plot(case: str, rows: list[dict], front: set[int], measure: str) -> str:
    """Error against wall time, log-log, each run a labelled point, the Pareto front a line (runs
    that went non-finite have no point: the tables list them)."""
    keep = [i for i, r in enumerate(rows) if math.isfinite(r["error"])]
    rows, front = [rows[i] for i in keep], {keep.index(i) for i in front}
    width, height, m = 720, 440, 70
    xs = [math.log10(max(r["wall_s"], 1e-6)) for r in rows]
    ys = [math.log10(max(r["error"], 1e-6)) for r in rows]
    x0, x1 = math.floor(min(xs)), math.ceil(max(xs) + 1e-9)
    y0, y1 = math.floor(min(ys)), math.ceil(max(ys) + 1e-9)
    x1, y1 = max(x1, x0 + 1), max(y1, y0 + 1)
    px = lambda v: m + (v - x0) / (x1 - x0) * (width - 2 * m)
    py = lambda v: height - m - (v - y0) / (y1 - y0) * (height - 2 * m)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" '
           f'font-size="11"><rect width="100%" height="100%" fill="white"/>',
           f'<text x="{width / 2}" y="20" text-anchor="middle" font-size="14">{case}: {measure} against wall time</text>']
    for d in range(x0, x1 + 1):
        out.append(f'<line x1="{px(d)}" y1="{m}" x2="{px(d)}" y2="{height - m}" stroke="#ddd"/>'
                   f'<text x="{px(d)}" y="{height - m + 16}" text-anchor="middle">1e{d} s</text>')
    for d in range(y0, y1 + 1):
        out.append(f'<line x1="{m}" y1="{py(d)}" x2="{width - m}" y2="{py(d)}" stroke="#ddd"/>'
                   f'<text x="{m - 6}" y="{py(d) + 4}" text-anchor="end">1e{d}</text>')
    chain = sorted(front, key=lambda i: xs[i])
    out.append('<polyline fill="none" stroke="#c33" stroke-width="1.5" points="'
               + " ".join(f"{px(xs[i]):.1f},{py(ys[i]):.1f}" for i in chain) + '"/>')
    for i, r in enumerate(rows):
        colour = "#c33" if i in front else "#369"
        out.append(f'<circle cx="{px(xs[i]):.1f}" cy="{py(ys[i]):.1f}" r="4" fill="{colour}"/>'
                   f'<text x="{px(xs[i]) + 6:.1f}" y="{py(ys[i]) - 6:.1f}" fill="{colour}">{r["setting"]}</text>')
    out.append(f'<text x="{width / 2}" y="{height - 20}" text-anchor="middle">wall time of the run (log)</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def markdown(case: str, rows: list[dict], front: set[int], measure: str, backend: str) -> str:
    also = ALSO[case]
    lines = [f"### {case} (error: {measure}; {backend})", "",
             "| knob | setting | particles | steps | wall s | error (mean +- sd) | " + " | ".join(also) + " | Pareto |",
             "|---" * (7 + len(also)) + "|"]
    for i, r in enumerate(rows):
        if "non_finite" in r:
            lines.append(f"| {r['knob']} | {r['setting']} | {int(r['particles']):,} | - | - | non-finite ({r['non_finite']}) | "
                         + " | ".join("-" for _ in also) + " |  |")
            continue
        lines.append(f"| {r['knob']} | {r['setting']} | {int(r['particles']):,} | {int(r['steps']):,} | {r['wall_s']:.3f} | "
                     f"{r['error']:.4f} +- {r['error_spread']:.4f} | " + " | ".join(f"{r[k]:+.4f}" for k in also)
                     + f" | {'yes' if i in front else ''} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sphcore.accuracy", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="the small sweep (2-core machine, minutes)")
    ap.add_argument("--backend", default="auto", choices=("auto", "cpu", "cuda"))
    ap.add_argument("--out", default="accuracy", help="folder for accuracy.csv, accuracy.md and the plots")
    ap.add_argument("--target", type=float, default=0.05, help="error to meet (the case's measure)")
    ap.add_argument("--repeats", type=int, default=3, help="starts per setting (the lattice, then jittered)")
    args = ap.parse_args(argv)
    if not (args.target > 0):
        ap.error(f"--target must be > 0, got {args.target}")
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    from .solver import backends

    backend = args.backend
    if backend == "auto":
        backend = "cuda" if backends()["cuda"]["usable"] else "cpu"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    by_case: dict[str, list[dict]] = {}
    for case, knob, setting, kwargs in sweep(args.quick):
        r = run(case, kwargs, backend, args.repeats)
        error = r["error"]
        row = {"case": case, "knob": knob, "setting": setting, **r}
        by_case.setdefault(case, []).append(row)
        print(f"{case:13s} {setting:34s} error {error:8.4f}  wall {r['wall_s']:7.3f} s  steps {r['steps']}"
              + (f"  NON-FINITE: {r['non_finite']}" if "non_finite" in r else ""), flush=True)
    text = io.StringIO()
    fields = sorted({k for rows in by_case.values() for r in rows for k in r})
    first = ["case", "knob", "setting", "error", "error_spread", "repeats", "wall_s", "steps", "particles"]
    writer = csv.DictWriter(text, fieldnames=first + [f for f in fields if f not in first])
    writer.writeheader()
    for rows in by_case.values():
        writer.writerows(rows)
    atomic_write(out / "accuracy.csv", lambda f: f.write(text.getvalue().encode()))
    tables = []
    for case, rows in by_case.items():
        front = pareto(rows)
        tables.append(markdown(case, rows, front, MEASURE[case], backend))
        atomic_write(out / f"{case}.svg", lambda f, c=case, r=rows, p=front: f.write(svg_plot(c, r, p, MEASURE[c]).encode()))
        meets = [r for r in rows if r["error"] <= args.target]
        if meets:
            best = min(meets, key=lambda r: r["wall_s"])
            print(f"{case}: cheapest setting with {MEASURE[case]} <= {args.target}: {best['knob']}: {best['setting']} "
                  f"({best['error']:.4f} in {best['wall_s']:.3f} s)")
        else:
            best = min(rows, key=lambda r: r["error"])
            print(f"{case}: no setting meets {MEASURE[case]} <= {args.target}; the best: {best['knob']}: "
                  f"{best['setting']} ({best['error']:.4f})")
    atomic_write(out / "accuracy.md", lambda f: f.write("\n".join(tables).encode()))
    print("\n".join(tables))
    print(f"wrote {out}/accuracy.csv, accuracy.md, " + ", ".join(f"{c}.svg" for c in by_case))
    return 0


if __name__ == "__main__":
    sys.exit(main())
