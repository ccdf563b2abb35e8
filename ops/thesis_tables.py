"""The thesis's result tables (Borlaug 2020), transcribed, for comparison with our runs.

Each `ThesisTable` cites its table and keeps the thesis's layout: algorithms (rows), groups (Position,
Orientation, Joints; or tau_thr, tau_dot_thr, tau_q, tau_dot_q), statistics (RMSE and maximum error; or
RMS) and cases (columns: "C-shape" / "C-shape w/moving head" in chapter 5, "Task 1" / "Task 2" in chapter 7,
one unnamed case in chapter 6).

Units: the thesis prints none. We read position in m, orientation and joint angles in rad (the code's units
and the magnitudes of the thesis's plots), thruster forces in N and joint torques in Nm, their rates per
second. Table 7.13 prints hat-tau where Tables 6.6, 6.8 and 7.7 print tau-dot in the same columns; we read it
as tau-dot.
"""

from __future__ import annotations

from dataclasses import dataclass

TRACKING = ("rmse", "max")
INPUTS = ("thrust", "thrust_rate", "joint_torque", "joint_torque_rate")
UNITS = {
    "position": "m",
    "orientation": "rad",
    "joints": "rad",
    "thrust": "N",
    "thrust_rate": "N/s",
    "joint_torque": "Nm",
    "joint_torque_rate": "Nm/s",
}

LAW_TO_ALGORITHM = {
    "sta_adaptive": "STA",
    "gsta": "GSTA",
    "gsta_adaptive": "AGSTA",
    "pid": "PID",
    "smc": "SMC",
    "fl": "FL",
}
"""Our law names (controller.laws.make) -> the thesis's row labels."""


@dataclass(frozen=True)
class ThesisTable:
    """One table. ``values[algorithm][group][stat]`` is a tuple with one number per case; stat is "rmse"/"max"
    for kind "tracking" and "rms" for kind "inputs". ``tasks`` is True when the cases are SRMTP tasks."""

    number: str
    caption: str
    kind: str
    cases: tuple[str, ...]
    values: dict
    tasks: bool = False

    @property
    def algorithms(self) -> tuple[str, ...]:
        return tuple(self.values)

    @property
    def groups(self) -> tuple[str, ...]:
        return tuple(next(iter(self.values.values())))

    def value(self, algorithm: str, group: str, stat: str, case: int = 0) -> float | None:
        """The number, or None when the table has no such row (e.g. an algorithm the thesis did not run)."""
        try:
            return self.values[algorithm][group][stat][case]
        except (KeyError, IndexError):
            return None


def _tracking(rows: dict[str, list[tuple[float, ...]]], groups=("position", "orientation")) -> dict:
    """rows[alg] = one tuple per group: (rmse per case..., max per case...)."""
    out = {}
    for alg, per_group in rows.items():
        out[alg] = {}
        for g, nums in zip(groups, per_group, strict=True):
            half = len(nums) // 2
            out[alg][g] = {"rmse": tuple(nums[:half]), "max": tuple(nums[half:])}
    return out


def _inputs(rows: dict[str, tuple[float, ...]], groups=INPUTS, n_cases: int = 1) -> dict:
    """rows[alg] = numbers in the thesis's column order: per group, one number per case."""
    out = {}
    for alg, nums in rows.items():
        if len(nums) != len(groups) * n_cases:
            raise ValueError(f"row {alg!r}: {len(nums)} numbers for {len(groups)} groups x {n_cases} cases")
        out[alg] = {g: {"rms": tuple(nums[i * n_cases : (i + 1) * n_cases])} for i, g in enumerate(groups)}
    return out


CH5_CASES = ("C-shape", "C-shape w/moving head")
TASKS = ("Task 1", "Task 2")
THR = ("thrust", "thrust_rate")

TABLES: dict[str, ThesisTable] = {
    t.number: t
    for t in (
        ThesisTable(
            "5.2",
            "Simulation: results without the HOSMO",
            "tracking",
            CH5_CASES,
            _tracking(
                {
                    "STA": [(0.0008, 0.0019, 0.0090, 0.0167), (0.0116, 0.0228, 0.0301, 0.0720)],
                    "GSTA": [(0.0054, 0.0068, 0.0303, 0.0327), (0.0114, 0.0193, 0.0330, 0.0535)],
                    "PID": [(0.0087, 0.0115, 0.0509, 0.0521), (0.0154, 0.0249, 0.0455, 0.0699)],
                }
            ),
        ),
        ThesisTable(
            "5.3",
            "Simulation: thruster forces without the HOSMO",
            "inputs",
            CH5_CASES,
            _inputs(
                {
                    "STA": (2.16, 1.89, 5.32, 2.19),
                    "GSTA": (1.84, 1.91, 5.05, 0.31),
                    "PID": (1.80, 1.87, 0.74, 0.67),
                },
                THR,
                2,
            ),
        ),
        ThesisTable(
            "5.4",
            "Simulation: results with the HOSMO",
            "tracking",
            CH5_CASES,
            _tracking(
                {
                    "STA": [(0.0009, 0.0032, 0.0091, 0.0271), (0.0078, 0.0198, 0.0206, 0.0676)],
                    "GSTA": [(0.0059, 0.0075, 0.0304, 0.0341), (0.0072, 0.0125, 0.0205, 0.0348)],
                    "PID": [(0.0083, 0.0112, 0.0497, 0.0524), (0.0147, 0.0245, 0.0434, 0.0692)],
                }
            ),
        ),
        ThesisTable(
            "5.5",
            "Simulation: thruster forces with the HOSMO",
            "inputs",
            CH5_CASES,
            _inputs(
                {
                    "STA": (2.25, 2.05, 15.78, 9.48),
                    "GSTA": (2.11, 2.22, 10.99, 7.90),
                    "PID": (1.82, 1.89, 1.43, 1.37),
                },
                THR,
                2,
            ),
        ),
        ThesisTable(
            "5.7",
            "Experiments: results without the HOSMO",
            "tracking",
            CH5_CASES,
            _tracking(
                {
                    "STA": [(0.0054, 0.0121, 0.0345, 0.0579), (0.0163, 0.0255, 0.0707, 0.1074)],
                    "GSTA": [(0.0133, 0.0327, 0.0446, 0.1039), (0.0210, 0.0216, 0.0740, 0.0674)],
                    "PID": [(0.0158, 0.0392, 0.0663, 0.1382), (0.0194, 0.0362, 0.0669, 0.1167)],
                }
            ),
        ),
        ThesisTable(
            "5.8",
            "Experiments: thruster forces without the HOSMO",
            "inputs",
            CH5_CASES,
            _inputs(
                {
                    "STA": (1.94, 2.76, 2.95, 7.24),
                    "GSTA": (1.82, 2.18, 1.46, 1.95),
                    "PID": (1.44, 2.14, 0.75, 0.93),
                },
                THR,
                2,
            ),
        ),
        ThesisTable(
            "5.9",
            "Experiments: results with the HOSMO",
            "tracking",
            CH5_CASES,
            _tracking(
                {
                    "STA": [(0.0064, 0.0177, 0.0640, 0.1007), (0.0087, 0.0215, 0.1035, 0.1321)],
                    "GSTA": [(0.0100, 0.0252, 0.0661, 0.0871), (0.0062, 0.0147, 0.0914, 0.0618)],
                    "PID": [(0.0143, 0.0394, 0.0549, 0.1428), (0.0181, 0.0431, 0.0779, 0.1327)],
                }
            ),
        ),
        ThesisTable(
            "5.10",
            "Experiments: thruster forces with the HOSMO",
            "inputs",
            CH5_CASES,
            _inputs(
                {
                    "STA": (3.02, 3.34, 17.49, 13.51),
                    "GSTA": (1.85, 2.23, 4.77, 5.05),
                    "PID": (1.71, 2.09, 4.27, 4.64),
                },
                THR,
                2,
            ),
        ),
        ThesisTable(
            "6.5",
            "Simulation: tracking results for the inspection case",
            "tracking",
            ("",),
            _tracking(
                {
                    "AGSTA": [(0.0007, 0.0052), (0.0066, 0.0262), (0.0050, 0.0305)],
                    "STA": [(0.0029, 0.0256), (0.0209, 0.0829), (0.0091, 0.0391)],
                    "GSTA": [(0.0014, 0.0114), (0.0056, 0.0300), (0.0130, 0.0421)],
                    "PID": [(0.0020, 0.0152), (0.0078, 0.0292), (0.0108, 0.0357)],
                },
                ("position", "orientation", "joints"),
            ),
        ),
        ThesisTable(
            "6.6",
            "Simulation: control inputs for the inspection case",
            "inputs",
            ("",),
            _inputs(
                {
                    "AGSTA": (1.8466, 7.2346, 0.8684, 0.6239),
                    "STA": (1.5135, 0.2469, 0.7505, 0.1109),
                    "GSTA": (1.8969, 6.6455, 0.7811, 2.4089),
                    "PID": (1.7548, 0.0423, 0.7665, 0.0182),
                }
            ),
        ),
        ThesisTable(
            "6.7",
            "Experiments: tracking results for the inspection case",
            "tracking",
            ("",),
            _tracking(
                {
                    "AGSTA": [(0.0096, 0.1021), (0.0134, 0.0824), (0.0212, 0.1890)],
                    "STA": [(0.0180, 0.1202), (0.0232, 0.1424), (0.0240, 0.1639)],
                    "GSTA": [(0.0069, 0.0390), (0.0160, 0.0834), (0.0187, 0.1073)],
                    "PID": [(0.0096, 0.0566), (0.0140, 0.0675), (0.0158, 0.1150)],
                },
                ("position", "orientation", "joints"),
            ),
        ),
        ThesisTable(
            "6.8",
            "Experiments: control inputs for the inspection case",
            "inputs",
            ("",),
            _inputs(
                {
                    "AGSTA": (3.3061, 4.2939, 2.4505, 0.1900),
                    "STA": (3.6476, 6.2583, 2.4103, 0.1964),
                    "GSTA": (3.2591, 1.3542, 2.6514, 0.8800),
                    "PID": (3.3327, 2.6029, 2.6013, 0.8044),
                }
            ),
        ),
        ThesisTable(
            "7.6",
            "Simulation: tracking results for the task-priority case",
            "tracking",
            TASKS,
            _tracking(
                {
                    "AGSTA": [(0.0313, 0.0382, 0.2295, 0.2124), (0.0113, 0.0146, 0.0698, 0.0787)],
                    "STA": [(0.0467, 0.0581, 0.3057, 0.2713), (0.0216, 0.0239, 0.1227, 0.1158)],
                    "GSTA": [(0.1106, 0.1177, 0.5683, 0.3832), (0.0483, 0.0550, 0.1816, 0.1755)],
                    "PID": [(0.0512, 0.0763, 0.2732, 0.2882), (0.0227, 0.0356, 0.0891, 0.1385)],
                }
            ),
            tasks=True,
        ),
        ThesisTable(
            "7.7",
            "Simulation: control inputs for the task-priority case",
            "inputs",
            ("",),
            _inputs(
                {
                    "AGSTA": (4.7933, 0.4191, 1.9777, 0.4487),
                    "STA": (5.8351, 0.7371, 2.4834, 0.8704),
                    "GSTA": (4.3251, 107.6121, 1.8879, 83.8284),
                    "PID": (5.4231, 0.1324, 2.3276, 0.0778),
                }
            ),
        ),
        ThesisTable(
            "7.12",
            "Experiments: tracking results for the task-priority case",
            "tracking",
            TASKS,
            _tracking(
                {
                    "AGSTA": [(0.0521, 0.0760, 0.3323, 0.4011), (0.0220, 0.0296, 0.1040, 0.1054)],
                    "STA": [(0.0651, 0.0839, 0.4213, 0.5638), (0.0235, 0.0321, 0.1253, 0.1831)],
                    "GSTA": [(0.0649, 0.0915, 0.4154, 0.5304), (0.0215, 0.0328, 0.1267, 0.1560)],
                    "PID": [(0.0851, 0.1020, 0.4900, 0.5545), (0.0263, 0.0366, 0.1394, 0.1797)],
                }
            ),
            tasks=True,
        ),
        ThesisTable(
            "7.13",
            "Experiments: control inputs for the task-priority case",
            "inputs",
            ("",),
            _inputs(
                {
                    "AGSTA": (5.0325, 7.8897, 2.1488, 0.3898),
                    "STA": (3.6394, 5.7950, 2.2093, 0.3645),
                    "GSTA": (3.6527, 3.3307, 2.2126, 0.3398),
                    "PID": (3.2469, 42.1036, 2.1960, 5.3478),
                }
            ),
        ),
    )
}
"""Every result table of chapters 5-7, by number ("Table 6.7" -> TABLES["6.7"])."""


def get(number: str) -> ThesisTable:
    """The table "6.7" (also "Table 6.7"); ValueError listing the known ones."""
    key = str(number).removeprefix("Table").strip()
    if key not in TABLES:
        raise ValueError(f"thesis table {number!r} is not transcribed (known: {', '.join(TABLES)})")
    return TABLES[key]


def parse_ref(ref: str) -> tuple[ThesisTable, int]:
    """ "5.2@C-shape w/moving head" or "5.2@2" -> (table, case index); no case -> the first case (for task
    tables the case index is irrelevant: every task is a row)."""
    number, _, case = str(ref).partition("@")
    table = get(number)
    if not case:
        return table, 0
    if case.isdigit() and 1 <= int(case) <= len(table.cases):
        return table, int(case) - 1
    names = [c.lower() for c in table.cases]
    if case.strip().lower() in names:
        return table, names.index(case.strip().lower())
    raise ValueError(
        f"table {table.number} has no case {case!r} (cases: {', '.join(map(repr, table.cases))})"
    )


def algorithm_of(law: str) -> str:
    """The thesis's row label for one of our law names (unknown names are returned upper-cased)."""
    return LAW_TO_ALGORITHM.get(law, law.upper())
