"""The CI entry points: the test command lives in .ci/test and README.md shows that very line; .ci/run runs
it, then `ruff check`, `ruff format --check` and `mypy`, and fails when any step fails (pytest's exit 5, no
tests, included). The scripts run for real here, in a scratch tree whose .ci/test, ruff and mypy are stand-ins with chosen exit
codes; the pre-commit config runs the same linter and type checker."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def ci_test_command() -> str:
    m = re.search(r'^TEST_COMMAND="(.+)"$', (ROOT / ".ci" / "test").read_text(), re.M)
    assert m, ".ci/test has no TEST_COMMAND= line"
    return m.group(1)


def test_the_readme_shows_the_test_command_of_ci_test():
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```(?:sh|bash|console)\n(.*?)```", readme, re.S)
    lines = [ln.split("#")[0].strip() for b in blocks for ln in b.splitlines()]
    assert ci_test_command() in lines, f"README.md does not show .ci/test's command {ci_test_command()!r}"
    assert "grep" not in (ROOT / ".ci" / "run").read_text()  # the command is not taken from the README


def _scratch(tmp_path: Path, test_rc: int, ruff_rc: int = 0, mypy_rc: int = 0) -> Path:
    root = tmp_path / f"t{test_rc}r{ruff_rc}m{mypy_rc}"
    (root / ".ci").mkdir(parents=True)
    shutil.copy(ROOT / ".ci" / "run", root / ".ci" / "run")
    (root / ".venv" / "bin").mkdir(parents=True)
    for path, rc in (
        (root / ".ci" / "test", test_rc),
        (root / ".venv" / "bin" / "ruff", ruff_rc),
        (root / ".venv" / "bin" / "mypy", mypy_rc),
    ):
        path.write_text(f'#!/bin/sh\necho {path.name} "$@" >> {root / "calls"}\nexit {rc}\n')
        path.chmod(0o755)
    return root


@pytest.mark.parametrize(
    ("test_rc", "ruff_rc", "mypy_rc", "want"),
    [(0, 0, 0, 0), (1, 0, 0, 1), (5, 0, 0, 1), (0, 1, 0, 1), (0, 0, 1, 1), (2, 1, 1, 1)],
)
def test_ci_run_fails_when_any_step_fails_and_on_no_tests(tmp_path, test_rc, ruff_rc, mypy_rc, want):
    root = _scratch(tmp_path, test_rc, ruff_rc, mypy_rc)
    proc = subprocess.run([str(root / ".ci" / "run")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == want, proc.stdout + proc.stderr
    if test_rc == 5:
        assert "no tests" in proc.stderr
    # every step ran, whatever the one before it said: one run shows every problem
    calls = [ln.strip() for ln in (root / "calls").read_text().splitlines()]
    assert calls == ["test", "ruff check .", "ruff format --check .", "mypy"], calls


def test_pre_commit_runs_the_same_linter_and_type_checker():
    config = (ROOT / ".pre-commit-config.yaml").read_text()
    assert "entry: .venv/bin/ruff check" in config and "entry: .venv/bin/mypy" in config
    assert "entry: .venv/bin/ruff format --check" in config
    run = (ROOT / ".ci" / "run").read_text()
    assert ".venv/bin/ruff check ." in run and ".venv/bin/mypy" in run
    assert ".venv/bin/ruff format --check ." in run
