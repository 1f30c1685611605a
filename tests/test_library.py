"""The built-in profile library and `centrifuge profiles`."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from core.errors import InvalidInput
from core.library import builtin, builtin_ids, builtin_summaries, load_profile, summarize
from core.machine import load_machine
from core.profile import check_against, evaluate, piecewise

# Durations by hand: a ramp lasts |delta G| / rate.
ROR = {g: (g - 1.4) / 6 + 15 + (g - 1.4) / 2 for g in (7.0, 7.5, 9.0)}
SACM_USAF = [(7, 10), (3, 5), (6, 5), (3, 5), (7, 10), (3, 5), (6, 5), (3, 5)]
USAF_PLATEAUS = [(5.0, 15), (6.0, 10), (5.0, 30), (7.5, 15)]
USAF_DURATION = (
    4.6 / 0.1
    + 4.6 / 1
    + 5 * 60
    + sum((g - 1.4) / 6 + s + (g - 1.4) / 2 for g, s in USAF_PLATEAUS)
    + (7 - 1.4) / 6
    + sum(s for _, s in SACM_USAF)
    + (4 + 3 + 3 + 4 + 4 + 3 + 3) / 6
    + (3 - 1.4) / 2
)
BURTON_LEVELS = [(4, 15), (9, 10), (4, 15), (8, 10), (4, 15), (6, 10), (4, 15), (9, 10), (4, 15)]
BURTON_DURATION = 115 + (2.6 + 5 + 5 + 4 + 4 + 2 + 2 + 5 + 5) / 6 + 2.6 / 2
SDT_DURATION = 0.8 / 0.5 + 60 + 0.8 / 0.5

EXPECTED = {
    # id: (machine, peak G, duration s)
    "gor-0.1": ("cfs", 9.0, 7.6 / 0.1 + 7.6 / 1),
    "relaxed-check": ("cfs", 6.0, 4.6 / 0.1 + 4.6 / 1),
    "ror-7g": ("cfs", 7.0, ROR[7.0]),
    "ror-7.5g": ("cfs", 7.5, ROR[7.5]),
    "ror-9g": ("cfs", 9.0, 7.6 / 6 + 15 + 7.6 / 2),
    "usaf-7.5g-sequence": ("cfs", 7.5, USAF_DURATION),
    "sacm-burton": ("cfs", 9.0, BURTON_DURATION),
    "sdt-2g-turn": ("sdt", 2.0, SDT_DURATION),
}


def holds(profile_id: str) -> list[tuple[float, float]]:
    """(G, seconds) of every interval of constant G, in order, seconds rounded to 1e-9 s."""
    profile = builtin(profile_id)
    pw = piecewise(profile, return_rate_g_s=1.0)
    flat = np.flatnonzero(np.diff(pw.g) == 0)
    return [(float(pw.g[k]), round(float(pw.t[k + 1] - pw.t[k]), 9)) for k in flat]


def test_the_library_holds_exactly_the_described_profiles():
    assert builtin_ids() == sorted(EXPECTED)


@pytest.mark.parametrize("profile_id", sorted(EXPECTED))
def test_every_built_in_flies_on_its_machine(profile_id):
    profile = builtin(profile_id)
    kind, _, _ = EXPECTED[profile_id]
    assert profile.machine == kind
    assert check_against(profile, load_machine(kind)) == []
    assert profile.name and profile.description and profile.source
    if kind == "cfs":
        assert profile.baseline_g == 1.4
        assert "PHYSICS.md" in profile.source
    # Each one ends at its baseline by itself: no return ramp is added.
    pw = piecewise(profile, return_rate_g_s=load_machine(kind).default_offset_rate_g_s)
    assert pw.segment.max() == len(profile.segments) - 1
    assert pw.g[-1] == profile.baseline_g


@pytest.mark.parametrize("profile_id", sorted(EXPECTED))
def test_peak_and_duration_are_the_hand_computed_ones(profile_id):
    _, peak, duration = EXPECTED[profile_id]
    summary = summarize(builtin(profile_id), profile_id=profile_id)
    assert summary.peak_g == peak
    assert summary.duration_s == pytest.approx(duration, rel=1e-12)


def test_ror_9g_by_hand():
    (summary,) = [s for s in builtin_summaries() if s.id == "ror-9g"]
    assert summary.duration_s == pytest.approx(7.6 / 6 + 15 + 7.6 / 2)
    assert holds("ror-9g") == [(9.0, 15.0)]
    pw = piecewise(builtin("ror-9g"), return_rate_g_s=1.0)
    # Halfway up the 6 G/s onset, 0.633 s in: 1.4 + 6 * 0.633 = 5.2 G.
    assert evaluate(pw, 7.6 / 12)[0] == pytest.approx(5.2)


def test_gradual_onsets_run_at_a_tenth_of_a_g_per_second():
    for profile_id, top in (("gor-0.1", 9.0), ("relaxed-check", 6.0)):
        pw = piecewise(builtin(profile_id), return_rate_g_s=1.0)
        g, _, _ = evaluate(pw, [0.0, 10.0, 20.0])
        np.testing.assert_allclose(g, [1.4, 2.4, 3.4])
        assert pw.peak_g == top
        assert "light loss" in builtin(profile_id).description


def test_burton_sacm_levels_and_length():
    assert holds("sacm-burton") == BURTON_LEVELS
    duration = summarize(builtin("sacm-burton"), profile_id="sacm-burton").duration_s
    assert abs(duration - 122) < 1
    text = builtin("sacm-burton").description
    assert "10, 8 and 6 G" in text and "9 G" in text


def test_usaf_sequence_runs_and_rests():
    levels = holds("usaf-7.5g-sequence")
    rest = (1.4, 60.0)
    assert levels == [
        rest,
        (5.0, 15.0),
        rest,
        (6.0, 10.0),
        rest,
        (5.0, 30.0),
        rest,
        (7.5, 15.0),
        rest,
        *[(float(g), float(s)) for g, s in SACM_USAF],
    ]
    assert "60 s rest" in builtin("usaf-7.5g-sequence").description


def test_sdt_turn_keeps_the_yaw_axis_inside_its_range():
    profile = builtin("sdt-2g-turn")
    sdt = load_machine("sdt")
    yaw = sdt.axes[sdt.index("yaw")]
    pw = piecewise(profile, return_rate_g_s=sdt.default_offset_rate_g_s)
    travel = profile.yaw_rate_deg_s * pw.duration
    assert profile.yaw_rate_deg_s == 4.0
    assert yaw.min_deg < travel < yaw.max_deg
    assert travel == pytest.approx(4 * SDT_DURATION)
    assert 1.2 <= profile.baseline_g <= 1.4
    assert holds("sdt-2g-turn") == [(2.0, 60.0)]
    rates = np.abs(np.diff(pw.g) / np.diff(pw.t))
    assert rates.max() <= 0.5


def test_cfs_built_ins_are_refused_by_the_sdt():
    issues = check_against(builtin("ror-9g"), load_machine("sdt"))
    fields = {i.field for i in issues}
    assert {"machine", "segments[0].to_g", "segments[0].rate_g_s"} <= fields


def test_unknown_built_in_names_the_known_ones():
    with pytest.raises(InvalidInput) as err:
        builtin("ror-12g")
    (issue,) = err.value.issues
    assert issue.field == "id" and issue.value == "ror-12g"
    for profile_id in EXPECTED:
        assert profile_id in issue.rule


def test_built_ins_are_shared_immutable_objects():
    assert builtin("ror-7g") is load_profile("ror-7g")
    with pytest.raises(ValueError, match="frozen"):
        builtin("ror-7g").baseline_g = 2.0


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "app", *args], capture_output=True, text=True, timeout=60
    )


def test_cli_profiles_json_lists_every_summary():
    out = run_cli("profiles", "--json")
    assert out.returncode == 0, out.stderr
    listed = json.loads(out.stdout)
    assert [p["id"] for p in listed] == sorted(EXPECTED)
    for entry in listed:
        machine, peak, duration = EXPECTED[entry["id"]]
        assert set(entry) == {
            "id",
            "name",
            "machine",
            "description",
            "source",
            "duration_s",
            "peak_g",
        }
        assert (entry["machine"], entry["peak_g"]) == (machine, peak)
        assert entry["duration_s"] == pytest.approx(duration)


def test_cli_profiles_table():
    out = run_cli("profiles")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    (ror,) = [line for line in lines if line.startswith("ror-9g ")]
    assert ror.split()[:4] == ["ror-9g", "cfs", "9.0", "20.1"]
    assert "ROR 9 G" in ror
    assert len(lines) == 1 + len(EXPECTED)
