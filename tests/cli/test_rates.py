"""`bnmrta rates`: the table a user is shown is the one the team bids at the start."""

from __future__ import annotations

import json
from pathlib import Path

import yaml
from typer.testing import CliRunner

from bnmrta.cli import app

#: robots standing between lattice points, a map with an obstacle, tasks of both kinds
OFF_LATTICE = {
    "name": "off-lattice",
    "map": {"bounds": [[-10, -10], [30, 30]], "resolution": 1.0,
            "obstacles": [{"min": [4.5, -3.5], "max": [6.5, 12.5]}]},
    "robots": [
        {"id": "R1", "skills": ["driving", "camera"], "battery": 3.4,
         "position": [0.37, 0.81]},
        {"id": "R2", "skills": ["driving", "camera", "sensor"], "battery": 3.9,
         "position": [-2.5, 7.25]},
        {"id": "R3", "skills": ["driving", "arm", "sensor"], "battery": 3.1,
         "position": [12.6, 2.05]},
        {"id": "R4", "skills": ["driving", "camera"], "battery": 2.8,
         "position": [8.999, -6.4], "speed": 1.5},
    ],
    "tasks": [
        {"id": "T1", "skills": ["driving", "camera"], "target": [14.3, 6.6], "work_time": 2},
        {"id": "T2", "skills": ["driving", "arm"], "target": [-4, 3], "deliver_to": [10.5, 10.5]},
        {"id": "T3", "robots": 2, "skills": ["driving", "camera"], "target": [20, 20]},
        {"id": "T4", "skills": ["driving", "sensor"], "target": [2.2, 15.7]},
    ],
}


def test_rates_json_equals_the_first_mrta_process_of_a_run(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(OFF_LATTICE))
    runner = CliRunner()
    shown = runner.invoke(app, ["rates", str(path), "--json"])
    assert shown.exit_code == 0, shown.output
    table = json.loads(shown.stdout)
    ran = runner.invoke(app, ["run", str(path), "--report", str(tmp_path / "rep")])
    assert ran.exit_code in (0, 1), ran.output
    first = json.loads((tmp_path / "rep" / "processes.json").read_text())[0]
    assert first["tasks"] == table["tasks"] and first["robots"] == table["robots"]
    assert first["rates"] == table["success_rate"]          # exactly, digit for digit
    assert any(0.0 < r < 1.0 for row in first["rates"] for r in row)
