"""The one way the benchmark scripts write their figures: replace (or append) their own `## heading` section
of docs/benchmarks.md, leaving every other section as it is. Scripts run as ``python benchmarks/<name>.py``,
so this module is importable beside them."""

from __future__ import annotations

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md"


def write_section(heading: str, text: str, doc: Path = DOC) -> None:
    """`text` starts with `heading` (a ``## ...`` line) and replaces that section up to the next ``## ``."""
    if not text.startswith(heading):
        raise ValueError(f"section text must start with its heading {heading!r}")
    old = doc.read_text() if doc.exists() else "# Benchmarks\n"
    pattern = re.compile(rf"^{re.escape(heading)}\n.*?(?=\n## |\Z)", re.S | re.M)
    if pattern.search(old):
        new = pattern.sub(lambda _m: text.rstrip("\n") + "\n", old, count=1)  # a blank line before the next
    else:
        new = old.rstrip("\n") + "\n\n" + text
    doc.write_text(new.rstrip("\n") + "\n")
