"""The one codec of the bus: messages <-> JSON bytes.

- `encode(msg)` is deterministic (fields in declaration order, map keys sorted, shortest round-trip floats),
  so the same message always gives the same bytes. It refuses non-finite numbers (NaN/inf must never travel)
  with an `EncodeError` naming the field, and, with ``check=True`` (the default), anything a receiver would
  reject (wrong array length, wrong type): a bug is reported at the publisher, not at every subscriber. numpy
  arrays and scalars are accepted in place of lists and numbers.
- `decode(type, payload, topic)` raises `DecodeError` naming the topic and the field (a JSON path such as
  ``$.position[2]``) on malformed JSON, wrong types, wrong array lengths, out-of-range values, unknown fields,
  non-finite numbers, and a schema version other than `SCHEMA_VERSION`.
"""

from __future__ import annotations

import math
import re
from typing import Any, TypeVar

import msgspec
import numpy as np

from bus.messages import SCHEMA_VERSION

T = TypeVar("T", bound=msgspec.Struct)

_PATH = re.compile(r" - at `([^`]*)`$")
_MISSING = re.compile(r"(?:missing required|contains unknown) field `([^`]*)`")


class DecodeError(ValueError):
    """A payload that is not a valid message: ``topic``, ``field`` (JSON path or "" when the whole payload is
    at fault) and ``reason``."""

    def __init__(self, topic: str, field: str, reason: str):
        self.topic, self.field, self.reason = topic, field, reason
        where = f" at {field}" if field else ""
        super().__init__(f"{topic}: {reason}{where}")


class EncodeError(ValueError):
    """A message that must not be sent: ``field`` is the JSON path of the value at fault."""

    def __init__(self, type_name: str, field: str, reason: str):
        self.field, self.reason = field, reason
        super().__init__(f"{type_name}: {reason} at {field}")


def _enc_hook(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise NotImplementedError(f"cannot encode objects of type {type(obj).__name__}")


_encoder = msgspec.json.Encoder(enc_hook=_enc_hook, order="deterministic")
_decoders: dict[type, msgspec.json.Decoder] = {}


def _decoder(tp: type[T]) -> msgspec.json.Decoder:
    dec = _decoders.get(tp)
    if dec is None:
        dec = _decoders[tp] = msgspec.json.Decoder(tp)
    return dec


def _find_non_finite(obj: Any, path: str) -> str | None:
    """The JSON path of the first NaN/inf inside `obj`, or None."""
    if isinstance(obj, float | np.floating):
        return None if math.isfinite(obj) else path
    if isinstance(obj, msgspec.Struct):
        for name in obj.__struct_fields__:
            found = _find_non_finite(getattr(obj, name), f"{path}.{name}")
            if found:
                return found
        return None
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "fc" and not np.isfinite(obj).all():
            bad = np.argwhere(~np.isfinite(obj))[0]
            return path + "".join(f"[{i}]" for i in bad)
        return None
    if isinstance(obj, list | tuple):
        for i, v in enumerate(obj):
            found = _find_non_finite(v, f"{path}[{i}]")
            if found:
                return found
        return None
    if isinstance(obj, dict):
        for k, v in obj.items():
            found = _find_non_finite(v, f"{path}.{k}")
            if found:
                return found
    return None


def _split(exc: Exception) -> tuple[str, str]:
    text = str(exc)
    m = _PATH.search(text)
    path, reason = (m.group(1), text[: m.start()]) if m else ("", text)
    missing = _MISSING.search(reason)
    if missing:
        path = (path or "$") + "." + missing.group(1)
    return path, reason


def encode(msg: msgspec.Struct, check: bool = True) -> bytes:
    """JSON bytes of `msg` (deterministic). EncodeError naming the field on NaN/inf or, with `check`, on any
    value the receiver's decoder would reject."""
    try:
        data = _encoder.encode(msg)
    except (TypeError, NotImplementedError, OverflowError) as exc:
        raise EncodeError(type(msg).__name__, "$", str(exc)) from None
    # msgspec writes NaN/inf as null and no message field is nullable, so "null" flags a non-finite number
    # (or the word inside a string: then the walk finds nothing and the message is fine).
    if b"null" in data:
        bad = _find_non_finite(msg, "$")
        if bad:
            raise EncodeError(type(msg).__name__, bad, "non-finite number")
    if check:
        try:
            _decoder(type(msg)).decode(data)
        except msgspec.ValidationError as exc:
            field, reason = _split(exc)
            raise EncodeError(type(msg).__name__, field, reason) from None
    return data


def decode(tp: type[T], payload: bytes | bytearray | memoryview, topic: str = "") -> T:
    """The message of type `tp` in `payload`; DecodeError naming `topic` and the field when it is not valid."""
    topic = topic or tp.__name__
    try:
        msg = _decoder(tp).decode(payload)
    except msgspec.ValidationError as exc:
        field, reason = _split(exc)
        if reason.endswith("got `null`"):
            reason += " (non-finite numbers are encoded as null and are refused)"
        raise DecodeError(topic, field, reason) from None
    except msgspec.DecodeError as exc:
        raise DecodeError(topic, "", str(exc)) from None
    except Exception as exc:  # noqa: BLE001 - e.g. a payload that is not bytes-like
        raise DecodeError(topic, "", f"{type(exc).__name__}: {exc}") from None
    header = getattr(msg, "header", None)
    if header is not None and header.v != SCHEMA_VERSION:
        reason = f"schema version {header.v}, this build reads {SCHEMA_VERSION}"
        raise DecodeError(topic, "$.header.v", reason)
    return msg


class _TickOnly(msgspec.Struct):
    tick: int


def peek_tick(payload: bytes) -> int | None:
    """The `tick` of a payload that failed to decode, if that much of it is readable (else None)."""
    try:
        tick = msgspec.json.decode(payload, type=_TickOnly).tick
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None
    return tick if tick >= 0 else None


def to_builtins(msg: msgspec.Struct) -> dict:
    """A plain dict of `msg` (for printing, analysis, tests)."""
    return msgspec.to_builtins(msg, enc_hook=_enc_hook)
