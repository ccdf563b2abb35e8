"""The key space: ``aiauv/<run>/<source>/<topic>`` and liveliness ``aiauv/<run>/alive/<node>``.

The run id is one key chunk, so two runs on one machine never see each other: every subscription of the rig is
under ``aiauv/<run>/``, and a run id cannot contain ``/`` or a wildcard.
"""

from __future__ import annotations

import re

ROOT = "aiauv"
_RUN = re.compile(r"[A-Za-z0-9_.\-]+")
_CHUNK = re.compile(r"[A-Za-z0-9_.\-]+")


def check_run_id(run_id: str) -> str:
    """`run_id` unchanged, or ValueError naming it: one non-empty chunk of letters, digits, '_', '.', '-'
    (no '/', '*', '$', '?', '#', spaces)."""
    if not isinstance(run_id, str) or not _RUN.fullmatch(run_id):
        raise ValueError(f"run id {run_id!r} is not valid: use letters, digits, '_', '.', '-' (no '/', '*')")
    return run_id


def _check_suffix(suffix: str, what: str = "key suffix") -> str:
    if not isinstance(suffix, str) or not suffix or not all(_CHUNK.fullmatch(c) for c in suffix.split("/")):
        raise ValueError(f"{what} {suffix!r} is not valid: '/'-separated chunks of letters, digits, '_.-'")
    return suffix


def run_prefix(run_id: str) -> str:
    """``aiauv/<run>``."""
    return f"{ROOT}/{check_run_id(run_id)}"


def key(run_id: str, suffix: str) -> str:
    """``aiauv/<run>/<suffix>``, e.g. key("r1", "plant/truth") == "aiauv/r1/plant/truth"."""
    return f"{run_prefix(run_id)}/{_check_suffix(suffix)}"


def alive_key(run_id: str, node: str) -> str:
    """The liveliness token of `node`: ``aiauv/<run>/alive/<node>``."""
    if "/" in str(node):
        raise ValueError(f"node name {node!r} must not contain '/'")
    return f"{run_prefix(run_id)}/alive/{_check_suffix(node, 'node name')}"


def alive_all(run_id: str) -> str:
    """Key expression matching every liveliness token of the run."""
    return f"{run_prefix(run_id)}/alive/*"


def run_all(run_id: str) -> str:
    """Key expression matching every message of the run: ``aiauv/<run>/**``."""
    return f"{run_prefix(run_id)}/**"


def split(run_id: str, full_key: str) -> str:
    """The suffix of `full_key` inside the run (inverse of `key`); ValueError when it is not in the run."""
    prefix = run_prefix(run_id) + "/"
    if not full_key.startswith(prefix):
        raise ValueError(f"key {full_key!r} is not under {prefix!r}")
    return full_key[len(prefix) :]
