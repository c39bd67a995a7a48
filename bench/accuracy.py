"""The accuracy study (sphcore.accuracy) as a benchmark: runs it and appends its tables, with the
date, commit and device, to bench/RESULTS.md.

    python bench/accuracy.py [--quick] [--backend auto|cpu|cuda] [--out accuracy] [--target E]

The plots need matplotlib; where it is missing, `python -m sphcore.accuracy --plot OUT` draws them
later from the CSV.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import report  # noqa: E402

import sphcore  # noqa: E402
from sphcore import accuracy  # noqa: E402


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    out = argv[argv.index("--out") + 1] if "--out" in argv else "accuracy"
    status = accuracy.main(argv)
    backend = argv[argv.index("--backend") + 1] if "--backend" in argv else "auto"
    if backend == "auto":
        backend = "cuda" if sphcore.backends()["cuda"]["usable"] else "cpu"
    device = report.device_name(backend)
    tables = (Path(out) / "accuracy.md").read_text()
    report.append_results("Accuracy against wall time (bench/accuracy.py" + (" --quick" if "--quick" in argv else "") + ")",
                          device, tables, notes="sphcore.accuracy: errors in column widths (front) and of rho g H (pressure).")
    return status


if __name__ == "__main__":
    sys.exit(main())
