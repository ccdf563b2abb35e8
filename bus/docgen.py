"""Generate the message reference of docs/bus.md from bus.messages (the code is the authority).

``python -m bus.docgen``           rewrite the generated section of docs/bus.md in place
``python -m bus.docgen --check``   exit 1 if docs/bus.md is not current (the test suite runs this check)

The generated section lies between the two marker lines below; everything else in docs/bus.md is prose.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from bus.messages import SCHEMA_VERSION, TOPICS, Header, json_schema

BEGIN = "<!-- BEGIN GENERATED: python -m bus.docgen -->"
END = "<!-- END GENERATED -->"
DOC = Path(__file__).resolve().parent.parent / "docs" / "bus.md"


def _type_of(prop: dict, defs: dict) -> str:
    if "$ref" in prop:
        return prop["$ref"].rsplit("/", 1)[-1]
    if "enum" in prop:
        return " \\| ".join(json.dumps(v) for v in prop["enum"])
    if "anyOf" in prop:
        return " \\| ".join(_type_of(p, defs) for p in prop["anyOf"])
    t = prop.get("type", "any")
    if t == "array":
        inner = _type_of(prop.get("items", {}), defs)
        lo, hi = prop.get("minItems"), prop.get("maxItems")
        n = f"{lo}" if lo is not None and lo == hi else ""
        return f"{inner}[{n}]"
    if t == "object" and "additionalProperties" in prop:
        return f"map string → {_type_of(prop['additionalProperties'], defs)}"
    bounds = []
    if "minimum" in prop:
        bounds.append(f"≥ {prop['minimum']:g}")
    if "maximum" in prop:
        bounds.append(f"≤ {prop['maximum']:g}")
    return t + (f" ({', '.join(bounds)})" if bounds else "")


def _table(name: str, schema: dict) -> list[str]:
    defs = schema["$defs"]
    body = defs[name]
    required = set(body.get("required", ()))
    lines = ["| field | JSON type | required | meaning |", "|---|---|---|---|"]
    for field, prop in body["properties"].items():
        desc = prop.get("description", "")
        if "items" in prop:
            desc = desc or prop["items"].get("description", "")
        default = "" if field in required else f"default {json.dumps(prop.get('default'))}"
        if field == "header":
            default = "filled by the runner"
        lines.append(
            f"| `{field}` | {_type_of(prop, defs)} | {'yes' if field in required else default} "
            f"| {desc.replace(chr(10), ' ')} |"
        )
    return lines


def generate() -> str:
    """The generated section (markers included)."""
    out = [BEGIN, "", f"Schema version: **{SCHEMA_VERSION}** (`header.v`).", ""]
    out += ["| key suffix | type |", "|---|---|"]
    out += [f"| `aiauv/<run>/{suffix}` | `{tp.__name__}` |" for suffix, tp in TOPICS.items()]
    out += ["", "### Header", "", (Header.__doc__ or "").replace("\n    ", " ").strip(), ""]
    out += _table("Header", json_schema(Header))
    for suffix, tp in TOPICS.items():
        schema = json_schema(tp)
        out += ["", f"### `{suffix}`: {tp.__name__}", ""]
        out += [" ".join((tp.__doc__ or "").split()), ""]
        out += _table(tp.__name__, schema)
        out += [
            "",
            "<details><summary>JSON Schema</summary>",
            "",
            "```json",
            json.dumps(schema, indent=1, sort_keys=True, ensure_ascii=False),
            "```",
            "",
            "</details>",
        ]
    out += ["", END]
    return "\n".join(out)


def render(text: str) -> str:
    """`text` (the whole docs/bus.md) with its generated section replaced (appended if it has none)."""
    gen = generate()
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        tail = rest.split(END, 1)[1]
        return head + gen + tail
    return text.rstrip("\n") + "\n\n" + gen + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bus.docgen", description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 when docs/bus.md is not current")
    ap.add_argument("--path", type=Path, default=DOC)
    args = ap.parse_args(argv)
    text = args.path.read_text() if args.path.exists() else "# The bus\n"
    new = render(text)
    if args.check:
        if new != text:
            print(f"{args.path} is not current: run python -m bus.docgen", file=sys.stderr)
            return 1
        return 0
    args.path.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
