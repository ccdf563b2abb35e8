"""Access control and authentication of a run, with Zenoh's own mechanisms (docs/ARCHITECTURE.md decisions).

A run with ``bus.access_control`` on (the default) is a star: one Zenoh *router* (``python -m bus.router``,
started by ``ops run``) listens on the run's endpoint; every process (the four rig nodes, the recorder, the
monitor, the launcher and ``ops estop``) is a Zenoh *client* of it and nothing else listens. Why a star:
Zenoh's user-password authentication is one-way (the side that accepts a link learns the username of the
side that opened it, never the reverse), so in a peer mesh half of the links carry messages of an unknown
sender; with a router every link is accepted by the router, which knows every sender's username and filters
every message on ingress with `access_control` rules by subject, default deny.

- **Authentication** (``transport.auth.usrpwd``): `write_credentials` makes ``RUN/access/`` (mode 0700) with
  one random password per process name (`secrets`), ``users.txt`` (the router's dictionary, ``user:password``
  lines) and ``<name>.json`` (``{"user", "password"}``: what a process presents), each 0600. A session without
  credentials, or with a wrong password, is refused at the link's opening (the router logs it).
- **Authorisation** (`acl`): each name may put only on its own keys (`PUBLISHES`), declare only its own
  liveliness token (``alive/<name>``); every authenticated name may subscribe, declare liveliness
  subscribers and query liveliness under the run's prefix; ``ops/control`` (start, stop, arm, disarm, fault)
  is put by ``ops`` alone; ``ops/events`` (the event log: lifecycle, info, stall, error) by ``ops`` and the
  four rig nodes; the recorder and the monitor subscribe only. Anything else is denied (default deny).

Pure logic and files; no Zenoh session is opened here.
"""

from __future__ import annotations

import json
import os
import secrets
import stat
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bus import keys

ACCESS_DIR = "access"
DICTIONARY = "users.txt"
CONTROL, EVENTS = "ops/control", "ops/events"
PUBLISHES: dict[str, tuple[str, ...]] = {
    "plant_emulator": ("plant/*", "robot/*", "clock", EVENTS),
    "mocap_bridge": ("mocap/*", EVENTS),
    "controller": ("controller/*", EVENTS),
    "thruster_driver": ("driver/command", EVENTS),
    "recorder": (),
    "monitor": (),
    "ops": (CONTROL, EVENTS),
}
"""Key suffixes (key expressions under ``aiauv/<run>/``) each process name may put on."""
NO_TOKEN = ("ops",)
"""Names that declare no liveliness token (the launcher and the operator's commands)."""
OBSERVE = ("declare_subscriber", "declare_liveliness_subscriber", "liveliness_query")
EGRESS = (
    "put",
    "delete",
    "declare_subscriber",
    "declare_queryable",
    "query",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)


class CredentialsError(ValueError):
    """A credentials file is missing, readable by others, or malformed; the message names the file."""


@dataclass(frozen=True)
class Credentials:
    user: str
    password: str

    @classmethod
    def load(cls, path: str | Path) -> Credentials:
        """``{"user", "password"}`` from `path`; CredentialsError naming the file when it cannot be read, is
        not JSON of that form, or is readable by group or others (a secret in a world-readable file)."""
        p = Path(path)
        try:
            mode = p.stat().st_mode
            data = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise CredentialsError(f"credentials file {p}: cannot read it: {exc}") from exc
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise CredentialsError(
                f"credentials file {p}: mode {stat.S_IMODE(mode):04o} lets others read it (chmod 600)"
            )
        if not (
            isinstance(data, Mapping)
            and isinstance(data.get("user"), str)
            and isinstance(data.get("password"), str)
            and data["user"]
            and data["password"]
        ):
            raise CredentialsError(f'credentials file {p}: expected {{"user": ..., "password": ...}}')
        return cls(data["user"], data["password"])


def _write_private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(path, 0o600)


def write_credentials(run_dir: str | Path, names: Iterable[str] = PUBLISHES) -> Path:
    """Make ``RUN/access/`` (0700) with the dictionary and one credentials file per name (0600 each); the
    directory's path. Passwords: 32 random URL-safe characters from `secrets`, new for every run."""
    d = Path(run_dir) / ACCESS_DIR
    d.mkdir(parents=True, exist_ok=True)
    os.chmod(d, 0o700)
    lines = []
    for name in names:
        if name not in PUBLISHES:
            raise ValueError(f"no access rules for process name {name!r} (known: {', '.join(PUBLISHES)})")
        password = secrets.token_urlsafe(24)
        lines.append(f"{name}:{password}\n")
        _write_private(d / f"{name}.json", json.dumps({"user": name, "password": password}) + "\n")
    _write_private(d / DICTIONARY, "".join(lines))
    return d


def credentials_path(run_dir: str | Path, name: str) -> Path:
    return Path(run_dir) / ACCESS_DIR / f"{name}.json"


def acl(run_id: str, names: Iterable[str] = PUBLISHES) -> dict[str, Any]:
    """The router's ``access_control`` section for run `run_id` (module docstring): default deny, one subject
    per username."""
    p = keys.run_prefix(run_id)
    names = list(names)
    rules: list[dict[str, Any]] = [
        {
            "id": "egress",
            "messages": list(EGRESS),
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": [f"{p}/**"],
        },
        {
            "id": "observe",
            "messages": list(OBSERVE),
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [f"{p}/**"],
        },
    ]
    subjects: list[dict[str, Any]] = [{"id": "members", "usernames": names}]
    policies: list[dict[str, Any]] = [{"rules": ["egress", "observe"], "subjects": ["members"]}]
    for name in names:
        own = [f"{p}/{s}" for s in PUBLISHES[name]]
        ids = []
        if own:
            rules.append(
                {
                    "id": f"put-{name}",
                    "messages": ["put"],
                    "flows": ["ingress"],
                    "permission": "allow",
                    "key_exprs": own,
                }
            )
            ids.append(f"put-{name}")
        if name not in NO_TOKEN:
            rules.append(
                {
                    "id": f"token-{name}",
                    "messages": ["liveliness_token"],
                    "flows": ["ingress"],
                    "permission": "allow",
                    "key_exprs": [keys.alive_key(run_id, name)],
                }
            )
            ids.append(f"token-{name}")
        if ids:
            subjects.append({"id": f"user-{name}", "usernames": [name]})
            policies.append({"rules": ids, "subjects": [f"user-{name}"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
