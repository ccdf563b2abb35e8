"""ops.report (plots, Markdown, terminal table, side-by-side comparison) and ops.thesis_tables (checked
against the thesis's own text where it is available)."""

from __future__ import annotations

import math
import re

import pytest
from test_ops_analysis import _by_hand, write_run

from ops import analysis as an
from ops import report as rp
from ops import thesis_tables as tt

NUM = re.compile(r"^-?\d+\.\d+$")


def _thesis_rows(text: str, number: str) -> dict[tuple[str, str], list[float]]:
    """The numeric rows under the caption "Table <number>:" -> {(algorithm, group): numbers}."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f"Table {number}:"))
    rows, alg = {}, ""
    for ln in lines[start + 1 : start + 25]:
        cells = [c.strip() for c in ln.split("\t")]
        nums = [float(c) for c in cells if NUM.match(c)]
        if not nums:
            if rows and ln.strip() and not ln.startswith(("Algorithm", "\t")):
                break
            continue
        words = [c for c in cells if c and not NUM.match(c)]
        if words and words[0] in ("STA", "GSTA", "PID", "AGSTA"):
            alg = words.pop(0)
        rows[(alg, words[0].lower() if words else "")] = nums
    return rows


@pytest.mark.parametrize("number", list(tt.TABLES))
def test_transcription_matches_the_thesis_text(number, thesis):
    table = tt.TABLES[number]
    rows = _thesis_rows(thesis.read_text(), number)
    assert {a for a, _ in rows} == set(table.algorithms)
    for (alg, group), nums in rows.items():
        if table.kind == "tracking":
            v = table.values[alg][group]
            assert list(v["rmse"]) + list(v["max"]) == nums, (alg, group)
        else:
            ours = [x for g in tt.INPUTS if g in table.values[alg] for x in table.values[alg][g]["rms"]]
            assert ours == nums, alg


def test_table_lookup_and_refs():
    t, case = tt.parse_ref("5.2@C-shape w/moving head")
    assert (t.number, case) == ("5.2", 1) and t.value("STA", "position", "rmse", case) == 0.0019
    assert tt.parse_ref("5.4@2")[1] == 1 and tt.parse_ref("Table 6.7")[0].number == "6.7"
    assert tt.get("6.8").value("GSTA", "joint_torque_rate", "rms") == 0.8800
    assert tt.get("6.8").value("SMC", "thrust", "rms") is None
    with pytest.raises(ValueError, match="no case"):
        tt.parse_ref("5.2@I-shape")
    with pytest.raises(ValueError, match="not transcribed"):
        tt.get("4.1")
    assert tt.algorithm_of("gsta_adaptive") == "AGSTA" and tt.algorithm_of("sta_adaptive") == "STA"


def test_report_plots_and_summary(tmp_path):
    write_run(tmp_path / "run.mcap", mocap_invalid={5, 6})
    log = an.read_mcap(tmp_path / "run.mcap")
    m = an.compute_metrics(log)
    md = rp.write_report(log, m, tmp_path / "report")
    text = md.read_text()
    for png in ("states.png", "errors.png", "inputs.png", "sigma.png", "gains.png", "timing.png"):
        assert (tmp_path / "report" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"({png})" in text
    e = _by_hand()
    assert f"| Position | {e['pos_rmse']:.4f} | {e['pos_max']:.4f} | m |" in text
    ori = f"| Orientation | {math.degrees(e['ori_rmse']):.4f} | {math.degrees(e['ori_max']):.4f} | deg |"
    assert ori in text
    assert "398/400 frames valid" in text
    summary = rp.terminal_summary(m)
    assert f"{e['thr_rms']:.4f}" in summary and "2000 messages read (complete)" in summary


def test_task_priority_comparison_has_a_row_per_task_beside_table_7_6(tmp_path):
    runs = []
    for law in ("gsta_adaptive", "pid"):
        write_run(tmp_path / f"{law}.mcap", tasks=True, law=law)
        runs.append((law, an.compute_metrics(an.read_mcap(tmp_path / f"{law}.mcap"))))
    text = rp.comparison_markdown(runs, [tt.parse_ref("7.6"), tt.parse_ref("7.7")], angles="rad")
    lines = text.splitlines()
    e = _by_hand()
    row = next(ln for ln in lines if ln.startswith("| pid | Position (task 1)"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[2]) == pytest.approx(e["pos_rmse"], abs=1e-4) and cells[3] == "0.0512"
    task2 = lines[lines.index(row) + 2]
    assert "Position (task 2)" in task2 and "0.0763" in task2 and f"{2 * e['pos_rmse']:.4f}" in task2
    agsta = next(ln for ln in lines if ln.startswith("| gsta_adaptive | ") and "4.7933" in ln)
    assert f"{e['thr_rms']:.4f}" in agsta  # Table 7.7's AGSTA tau_thr beside ours
