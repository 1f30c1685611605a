"""Machine presets, user machine files and `centrifuge machine`."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from core.errors import InvalidInput
from core.machine import load_machine


def preset_dict(kind):
    return load_machine(kind).to_contract()


@pytest.mark.parametrize("kind", ["cfs", "sdt"])
def test_presets_load_and_round_trip_through_a_user_file(kind, tmp_path):
    machine = load_machine(kind)
    path = tmp_path / "m.json"
    path.write_text(json.dumps(machine.to_contract()))
    assert load_machine(str(path)) == machine


def test_preset_geometry_and_ranges_are_the_papers():
    cfs, sdt = load_machine("cfs"), load_machine("sdt")
    assert cfs.a1 == 8.0 and cfs.d2 == 0.0
    assert sdt.a1 == 2.394 and sdt.d2 == 1.957
    assert [(a.min_deg, a.max_deg) for a in cfs.axes] == [(None, None), (-180, 180), (-360, 360)]
    assert [(a.min_deg, a.max_deg) for a in sdt.axes[1:]] == [(-360, 360)] * 3
    assert cfs.interpolation_period_s == 0.005 and cfs.servo_period_s == 0.001
    assert cfs.servo_steps_per_tick == 5
    # 9 G plateau on 8 m needs 3.311 rad/s; the arm must reach it with margin.
    assert cfs.axes[0].limits_rad.vel > 3.311 * 1.2
    for machine in (cfs, sdt):
        assert set(machine.body_points_m) == {"head", "heart", "feet"}
        for axis in machine.axes:
            assert axis.why, f"{machine.kind} {axis.name} has no reasoning beside its limits"


def test_contract_fields_are_present():
    data = preset_dict("cfs")
    for key in (
        "name",
        "kind",
        "dh",
        "axes",
        "max_g",
        "max_onset_g_s",
        "interpolation_period_s",
        "servo_period_s",
    ):
        assert key in data
    assert set(data["dh"][0]) == {"theta_offset_deg", "d_m", "a_m", "alpha_deg"}
    axis_keys = {"name", "min_deg", "max_deg", "max_vel_deg_s", "max_acc_deg_s2", "max_jerk_deg_s3"}
    assert axis_keys <= set(data["axes"][0])


@pytest.mark.parametrize(
    ("edit", "field", "words"),
    [
        (
            lambda d: d["axes"][1].update(max_vel_deg_s=-5.0),
            "axes[1].max_vel_deg_s",
            "greater than 0",
        ),
        (lambda d: d.update(max_g="nine"), "max_g", "valid number"),
        (lambda d: d["axes"][2].update(min_deg=10.0, max_deg=-10.0), "axes[2]", "below max_deg"),
        (lambda d: d["dh"][1].update(alpha_deg=45.0), "(root)", "dh[1].alpha_deg: 45.0"),
        (lambda d: d["axes"].pop(), "(root)", "axes: a cfs machine has the axes"),
        (lambda d: d.update(servo_period_s=0.002), "(root)", "whole number"),
        (lambda d: d.update(colour="red"), "colour", "not permitted"),
    ],
)
def test_a_bad_user_file_names_the_field(tmp_path, edit, field, words):
    data = preset_dict("cfs")
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(InvalidInput) as err:
        load_machine(str(path))
    fields = [i.field for i in err.value.issues]
    assert field in fields, fields
    assert words in str(err.value)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(InvalidInput, match="cannot be read"):
        load_machine(str(tmp_path / "missing.json"))
    path = tmp_path / "broken.json"
    path.write_text('{"name": ')
    with pytest.raises(InvalidInput, match="not valid JSON"):
        load_machine(str(path))


def test_limits_in_radians():
    roll = load_machine("cfs").axes[1].limits_rad
    assert roll.max == pytest.approx(math.pi)
    assert load_machine("cfs").axes[0].limits_rad.max == math.inf


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "app", *args], capture_output=True, text=True, timeout=60
    )


def test_cli_machine_prints_the_dh_table_and_json():
    text = run_cli("machine", "sdt")
    assert text.returncode == 0
    assert "yaw" in text.stdout and "1.957" in text.stdout
    js = run_cli("machine", "cfs", "--json")
    assert js.returncode == 0
    assert json.loads(js.stdout)["dh"][0]["a_m"] == 8.0


def test_cli_machine_refuses_a_bad_file_with_exit_2(tmp_path):
    data = preset_dict("sdt")
    data["max_onset_g_s"] = 0
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    out = run_cli("machine", str(path))
    assert out.returncode == 2
    assert "max_onset_g_s" in out.stderr and "greater than 0" in out.stderr
