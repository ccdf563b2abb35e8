"""Shared test configuration: where the thesis text is.

The thesis (`shared/seed/000_84c7fa1e0f07e657.txt`) is not part of the repository; it lies beside the clone
(`../shared`, as on the developers' machines and in CI). AIAUV_THESIS overrides the path. Tests that read it
skip on a machine without it, except under CI (CI=true), where a missing thesis is an error: a silent skip
there would hide that the transcribed tables were never checked.
"""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SEED = Path("seed") / "000_84c7fa1e0f07e657.txt"


def thesis_path() -> Path | None:
    candidates = [os.environ.get("AIAUV_THESIS"), ROOT.parent / "shared" / SEED, Path("/work/shared") / SEED]
    for c in candidates:
        if c and Path(c).is_file():
            return Path(c)
    return None


@pytest.fixture(scope="session")
def thesis() -> Path:
    path = thesis_path()
    if path is None:
        message = "the thesis text is not beside the clone (../shared/seed/) and AIAUV_THESIS is unset"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message)
        pytest.skip(message)
    return path
