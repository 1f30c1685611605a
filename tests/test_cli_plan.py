"""`centrifuge plan` per the contract: report, CSV, exit codes, nothing written on refusal."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from core import kinematics as kin
from core.machine import load_machine
from core.trajectory import PHASES, csv_columns, read_csv


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "app", "plan", *args], capture_output=True, text=True, timeout=120
    )


def test_plan_a_builtin_writes_the_trajectory_csv(tmp_path):
    out = tmp_path / "ror.csv"
    done = run("ror-7g", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "FEASIBLE" in done.stdout
    text = out.read_text()
    assert text.splitlines()[0] == ",".join(csv_columns(3))
    cols = read_csv(text)
    assert set(cols["phase"]) <= set(PHASES)
    q = np.column_stack([cols[f"q{i}"] for i in (1, 2, 3)])
    dq = np.column_stack([cols[f"dq{i}"] for i in (1, 2, 3)])
    ddq = np.column_stack([cols[f"ddq{i}"] for i in (1, 2, 3)])
    felt = kin.felt_g(load_machine("cfs"), q, dq, ddq)
    np.testing.assert_allclose(felt, np.column_stack([cols["gx"], cols["gy"], cols["gz"]]))
    profile = np.array(cols["phase"]) == "profile"
    assert np.all(np.isfinite(cols["g_cmd"][profile]))
    assert np.all(np.isnan(cols["g_cmd"][~profile]))
    assert np.all(cols["segment"][~profile] == -1)


def test_plan_json_report():
    done = run("sdt-2g-turn", "--json")
    assert done.returncode == 0
    report = json.loads(done.stdout)
    assert report["feasible"] is True and report["machine"] == "SDT-2.4"
    assert [a["axis"] for a in report["axes"]] == ["arm", "yaw", "roll", "pitch"]


def test_infeasible_profile_exits_2_and_writes_nothing(tmp_path):
    path = tmp_path / "spike.json"
    path.write_text(
        json.dumps(
            {
                "name": "spike",
                "baseline_g": 1.4,
                "segments": [{"type": "table", "t_s": [0, 1, 2], "g": [1.4, 7.4, 1.4]}],
            }
        )
    )
    out = tmp_path / "never.csv"
    done = run(str(path), "--out", str(out))
    assert done.returncode == 2
    assert "cannot be flown" in done.stderr and "VIOLATION" in done.stdout
    assert not out.exists() and not list(tmp_path.glob(".never*"))


def test_invalid_profile_exits_2_naming_the_field(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("t_s,g\n0,1.4\n1,11.0\n2,1.4\n")
    out = tmp_path / "never.csv"
    done = run(str(path), "--out", str(out))
    assert done.returncode == 2
    assert "g[1]" in done.stderr and "max G" in done.stderr
    assert not out.exists()


def test_wrong_machine_for_the_profile_is_refused():
    done = run("sdt-2g-turn", "--machine", "cfs")
    assert done.returncode == 2
    assert "machine" in done.stderr
