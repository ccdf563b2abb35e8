"""The ``--json`` flag of the ``ops`` commands, one pattern for all (docs/operating.md "Machine-readable
output"): `add_json_flag` on a parser, then `emit(obj)` prints one JSON document on stdout (non-finite
numbers as null, paths as strings, keys sorted) instead of the human-readable text. Errors stay plain text on
stderr (``ops check --json`` also puts its refusal in the document) and the exit codes are the same with and
without ``--json``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any


def add_json_flag(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout instead of text")
    return p


def safe(x: Any) -> Any:
    """`x` with non-finite floats as None, paths and other objects as strings, tuples as lists."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [safe(v) for v in x]
    if x is None or isinstance(x, (bool, int, str)):
        return x
    if isinstance(x, Path):
        return str(x)
    return str(x)


def dumps(obj: Any) -> str:
    return json.dumps(safe(obj), indent=2, sort_keys=True, allow_nan=False)


def emit(obj: Any, out=None) -> None:
    (out or sys.stdout).write(dumps(obj) + "\n")
