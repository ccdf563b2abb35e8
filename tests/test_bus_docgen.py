"""bus.docgen: docs/bus.md documents every topic with the schema the code generates, and is current."""

import json
import re
import subprocess
import sys

from bus import docgen
from bus.messages import TOPICS, json_schema


def test_docs_bus_md_is_current():
    r = subprocess.run([sys.executable, "-m", "bus.docgen", "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_every_topic_and_its_schema_are_in_the_doc():
    text = docgen.DOC.read_text()
    blocks = re.findall(r"### `([^`]+)`: (\w+).*?```json\n(.*?)\n```", text, re.S)
    assert [(s, t) for s, t, _ in blocks] == [(s, tp.__name__) for s, tp in TOPICS.items()]
    for suffix, _, schema in blocks:
        assert json.loads(schema) == json_schema(TOPICS[suffix])


def test_stale_doc_is_detected(tmp_path):
    p = tmp_path / "bus.md"
    p.write_text(docgen.render("# The bus\n").replace('"minItems": 4', '"minItems": 3', 1))
    assert docgen.main(["--check", "--path", str(p)]) == 1
    assert docgen.main(["--path", str(p)]) == 0 and docgen.main(["--check", "--path", str(p)]) == 0
