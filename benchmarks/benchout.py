"""The one way a benchmark script records its results: ``benchmarks/out/<script>.json``, never a doc.

`save(__file__, heading, detail, rows)` writes::

    {"script": "bench_plant.py", "heading": "Plant physics step", "detail": "<Markdown section>",
     "rows": [{"figure": ..., "value": ..., "unit": ..., "baseline": ..., "baseline_value": ...,
               "ratio": ..., "bar": ..., "command": ...}, ...],
     "machine": {...}, "date": "YYYY-MM-DD", "quick": false}

`benchmarks/run_all` collects every file into docs/benchmarks.md (one table of the rows, then each script's
detail section). Scripts run as ``python benchmarks/<name>.py``, so this module is importable beside them;
benchmarks/README.md has the convention.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
from pathlib import Path

OUT = Path(__file__).resolve().parent / "out"
ROW_KEYS = ("figure", "value", "unit", "baseline", "baseline_value", "ratio", "bar", "command")


def machine() -> dict:
    """What the figures were measured on: CPU model, cores, Python, load average at the time."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "load_1min": round(load, 2),
    }


def row(
    figure: str,
    value: float,
    unit: str,
    baseline: str,
    baseline_value: float,
    bar: str = "",
    command: str = "",
    ratio: float | None = None,
) -> dict:
    """One line of the table: a figure, its same-run baseline, their ratio (value / baseline unless given)."""
    if ratio is None:
        ratio = value / baseline_value if baseline_value else float("nan")
    return {
        "figure": figure,
        "value": float(value),
        "unit": unit,
        "baseline": baseline,
        "baseline_value": float(baseline_value),
        "ratio": float(ratio),
        "bar": bar,
        "command": command,
    }


def save(
    script: str,
    heading: str,
    detail: str,
    rows: list[dict] | None = None,
    quick: bool = False,
    out_dir: Path | None = None,
) -> Path:
    """Write ``<out_dir>/<script stem>.json`` (see the module docstring); returns its path."""
    rows = list(rows or ())
    for r in rows:
        missing = [k for k in ROW_KEYS if k not in r]
        if missing:
            raise ValueError(f"{Path(script).name}: a result row lacks {missing}")
    out_dir = OUT if out_dir is None else Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / (Path(script).stem + ".json")
    data = {
        "script": Path(script).name,
        "heading": heading.lstrip("# ").strip(),
        "detail": detail,
        "rows": rows,
        "machine": machine(),
        "date": datetime.date.today().isoformat(),
        "quick": quick,
    }
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path
