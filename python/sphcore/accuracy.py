"""`python -m sphcore.accuracy`: what accuracy costs in time. Sweeps the accuracy knobs over the
validation cases (sphcore.validation) on one backend and writes, into --out:

    accuracy.csv      one row per run: case, knob, setting, error(s), wall time, steps, particles
    accuracy.md       the same as markdown tables, Pareto-optimal rows marked
    <case>.svg        error against wall time, log-log (matplotlib), the Pareto front drawn, the
                      target and the cheapest setting within it marked

and prints the cheapest setting that meets the target (issue 7's: 0.05 a for the front, 0.01 rho g H
for the bottom pressure; --target sets one for every case) for each case. The
CSV and tables are written first, so a machine without matplotlib loses nothing:
`python -m sphcore.accuracy --plot DIR` draws the plots of DIR/accuracy.csv later, elsewhere.

Cases and their error measure: "martin_moyce", the surge front's largest error after the fitted
time shift over T <= 3, in column widths a; "hydrostatic", the bottom layer's pressure error,
relative to rho g H. Knobs: resolution, precision, time step (adaptive CFL factor, fixed steps),
stiffness (gas constant, or Tait's equation of state with c0 from a target density error), walls
(clamp, analytic, or boundary particles on them), pressure force (the average of the pair's
pressures, or Monaghan's full gradient), pressure solver (DFSPH, by its tolerance). `--quick` is a
small sweep for a 2-core machine (minutes); the full one is for the GPU machine.

    python -m sphcore.accuracy [--quick] [--backend auto|cpu|cuda] [--out accuracy] [--target E] [--repeats 3]
    python -m sphcore.accuracy --plot accuracy [--target E]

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
# The error each case's measure should meet, unless --target says otherwise: issue 7's targets
# (the front within 5% of the column width, the bottom pressure within 1% of rho g H).
TARGET = {"martin_moyce": 0.05, "hydrostatic": 0.01}
# further measures shown beside it in the tables
ALSO = {"martin_moyce": ("front_error", "height_error", "height_error_shifted"), "hydrostatic": ("depth_error", "profile_pressure_error")}


def target_for(case: str, chosen: float | None) -> float:
    """The error `case` is held to: --target's value if given, else the case's own (TARGET)."""
    return TARGET[case] if chosen is None else chosen


def sweep(quick: bool) -> list[tuple[str, str, str, dict]]:
    """(case, knob, setting label, scene-builder keyword arguments) of every run."""
    runs = []
    mm_res = (12, 16, 24, 32) if quick else (16, 24, 32, 48, 64)
    mm_base = 24 if quick else 32
    # the column's walls: analytic (settled behind the gate, clamp walls leave the 4-deep slab far
    # below its height: validation.settle_behind_gate), unless a row says otherwise. The rows of
    # clamp walls give them by their old name, "seed", as their labels do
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
        # the quick sweep's deeper tank leaves the tightest tolerance out (its two rows are the
        # dearest of the quick sweep); the shallow tank and the full sweep keep it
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


# What each case's error measure is, for the plots' axes.
MEASURE_LABEL = {"martin_moyce": "front error after the time shift [column widths a]",
                 "hydrostatic": "bottom pressure error [rho g H]"}


def cheapest_within(rows: list[dict], target: float) -> int | None:
    """Index of the quickest row whose error is at most `target` (None if none is)."""
    meets = [i for i, r in enumerate(rows) if r["error"] <= target and math.isfinite(r["wall_s"])]
    return min(meets, key=lambda i: rows[i]["wall_s"]) if meets else None


def plot_figure(case: str, rows: list[dict], front: set[int], target: float, backend: str | None = None):
    """Error against wall time (matplotlib, log-log): every setting a point with its spread (one
    standard deviation over its starts), the Pareto front a red line through its settings (each
    labelled), the target a dashed line and the cheapest setting that meets it a star. Settings
    that went non-finite have no point (the tables list them). Returns the matplotlib Figure."""
    from matplotlib.figure import Figure  # no pyplot: no GUI backend, no global state

    keep = [i for i, r in enumerate(rows) if math.isfinite(r["error"]) and math.isfinite(r["wall_s"])]
    fig = Figure(figsize=(9, 5.5), layout="constrained")
    ax = fig.subplots()
    ax.set_xscale("log")
    ax.set_yscale("log")
    wall = [rows[i]["wall_s"] for i in keep]
    error = [rows[i]["error"] for i in keep]
    # the spread's lower bar stops short of zero, which a log axis cannot show
    below = [min(rows[i]["error_spread"], 0.9 * rows[i]["error"]) for i in keep]
    above = [rows[i]["error_spread"] for i in keep]
    ax.errorbar(wall, error, yerr=[below, above], fmt="o", color="#369", ecolor="#9ab", ms=4, capsize=2,
                label="settings (mean of the starts, +- sd)", zorder=2)
    chain = sorted((i for i in front if i in keep), key=lambda i: rows[i]["wall_s"])
    ax.plot([rows[i]["wall_s"] for i in chain], [rows[i]["error"] for i in chain], "-o", color="#c33", ms=5,
            label="Pareto front", zorder=3)
    ax.axhline(target, ls="--", color="#777", lw=1, label=f"target {target:g}")
    best = cheapest_within(rows, target)
    if best is not None:
        ax.plot([rows[best]["wall_s"]], [rows[best]["error"]], "*", color="#e90", ms=14, zorder=4,
                label=f"cheapest within the target: {rows[best]['setting']}")
    if keep:  # the limits from the data, padded by 1.5 times each way (autoscaling one point gives none)
        ax.set_xlim(min(wall) / 1.5, max(wall) * 1.5)
        ax.set_ylim(min(min(e - b for e, b in zip(error, below)), target) / 1.5,
                    max(max(e + a for e, a in zip(error, above)), target) * 1.5)
    lo, hi = (math.log10(v) for v in ax.get_xlim())
    for i in chain:  # labels to the right of their points, or to the left in the right third
        right = (math.log10(rows[i]["wall_s"]) - lo) / (hi - lo) > 2 / 3
        ax.annotate(rows[i]["setting"], (rows[i]["wall_s"], rows[i]["error"]), xytext=(-5 if right else 5, 4),
                    textcoords="offset points", ha="right" if right else "left", fontsize=7, color="#c33")
    ax.set_xlabel("wall time of one run [s]")
    ax.set_ylabel(MEASURE_LABEL[case])
    ax.set_title(f"{case}: error against wall time" + (f" ({backend})" if backend else ""))
    ax.grid(True, which="both", color="#eee", lw=0.6)
    fig.legend(fontsize=8, loc="outside lower center", ncols=2)
    return fig


def write_plots(out: Path, by_case: dict[str, list[dict]], target: float | None, backend: str | None) -> list[str]:
    """<case>.svg in `out` for each case (atomically), the target `target` or the case's own
    (TARGET). Returns the names written; none, with the way to draw them later, if matplotlib is
    not installed."""
    try:
        import matplotlib as mpl
    except ImportError:
        print(f"matplotlib is not installed, so the plots were not drawn; the CSV and tables are written. "
              f"To draw them: pip install matplotlib && python -m sphcore.accuracy --plot {out}")
        return []
    names = []
    with mpl.rc_context({"svg.hashsalt": "sphcore", "svg.fonttype": "none"}):  # the same file for the same rows
        for case, rows in by_case.items():
            fig = plot_figure(case, rows, pareto(rows), target_for(case, target), backend)
            atomic_write(out / f"{case}.svg", lambda f, fig=fig: fig.savefig(f, format="svg", metadata={"Date": None}))
            names.append(f"{case}.svg")
    return names


# The CSV's text columns; every other column is a number (empty where a row has no such measure).
TEXT_FIELDS = ("case", "knob", "setting", "backend", "non_finite")


def read_rows(path: Path) -> dict[str, list[dict]]:
    """The rows of an accuracy.csv this module wrote, by case, with their numbers as floats."""
    by_case: dict[str, list[dict]] = {}
    with open(path, newline="") as f:
        for line, row in enumerate(csv.DictReader(f), start=2):
            parsed = {}
            for key, value in row.items():
                if key in TEXT_FIELDS or value == "":
                    if value != "":
                        parsed[key] = value
                    continue
                try:
                    parsed[key] = float(value)
                except ValueError:
                    raise ValueError(f"{path}, line {line}: column {key!r} must be a number, got {value!r}") from None
            missing = [k for k in ("case", "setting", "error", "error_spread", "wall_s") if k not in parsed]
            if missing:
                raise ValueError(f"{path}, line {line}: missing {', '.join(missing)} (is it an accuracy.csv?)")
            if parsed["case"] not in MEASURE:
                raise ValueError(f"{path}, line {line}: case {parsed['case']!r} is none of {', '.join(MEASURE)}")
            by_case.setdefault(parsed["case"], []).append(parsed)
    return by_case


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
    ap.add_argument("--target", type=float, help="error every case should meet (its own measure); default: "
                    + ", ".join(f"{case} {t:g}" for case, t in TARGET.items()))
    ap.add_argument("--repeats", type=int, default=3, help="starts per setting (the lattice, then jittered)")
    ap.add_argument("--plot", metavar="DIR", help="run nothing: draw the plots of DIR/accuracy.csv (a sweep's) again")
    args = ap.parse_args(argv)
    if args.target is not None and not (args.target > 0):
        ap.error(f"--target must be > 0, got {args.target}")
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    if args.plot is not None:
        folder = Path(args.plot)
        if not (folder / "accuracy.csv").is_file():
            ap.error(f"--plot: {folder / 'accuracy.csv'} does not exist")
        by_case = read_rows(folder / "accuracy.csv")
        backends_seen = {r.get("backend") for rows in by_case.values() for r in rows}
        names = write_plots(folder, by_case, args.target, backends_seen.pop() if len(backends_seen) == 1 else None)
        if names:
            print(f"wrote {folder}/" + ", ".join(names))
        return 0 if names else 1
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
        row = {"case": case, "knob": knob, "setting": setting, "backend": backend, **r}
        by_case.setdefault(case, []).append(row)
        print(f"{case:13s} {setting:34s} error {error:8.4f}  wall {r['wall_s']:7.3f} s  steps {r['steps']}"
              + (f"  NON-FINITE: {r['non_finite']}" if "non_finite" in r else ""), flush=True)
    text = io.StringIO()
    fields = sorted({k for rows in by_case.values() for r in rows for k in r})
    first = ["case", "knob", "setting", "error", "error_spread", "repeats", "wall_s", "steps", "particles", "backend"]
    writer = csv.DictWriter(text, fieldnames=first + [f for f in fields if f not in first])
    writer.writeheader()
    for rows in by_case.values():
        writer.writerows(rows)
    atomic_write(out / "accuracy.csv", lambda f: f.write(text.getvalue().encode()))
    tables = []
    for case, rows in by_case.items():
        front = pareto(rows)
        tables.append(markdown(case, rows, front, MEASURE[case], backend))
        target = target_for(case, args.target)
        cheapest = cheapest_within(rows, target)
        if cheapest is not None:
            best = rows[cheapest]
            print(f"{case}: cheapest setting with {MEASURE[case]} <= {target:g}: {best['knob']}: {best['setting']} "
                  f"({best['error']:.4f} in {best['wall_s']:.3f} s)")
        else:
            best = min(rows, key=lambda r: r["error"])
            print(f"{case}: no setting meets {MEASURE[case]} <= {target:g}; the best: {best['knob']}: "
                  f"{best['setting']} ({best['error']:.4f})")
    atomic_write(out / "accuracy.md", lambda f: f.write("\n".join(tables).encode()))
    print("\n".join(tables))
    plots = write_plots(out, by_case, args.target, backend)
    print(f"wrote {out}/" + ", ".join(["accuracy.csv", "accuracy.md", *plots]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
