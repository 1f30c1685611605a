"""G-profiles: the JSON and CSV formats, their validation, machine checks and the commanded G."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from core.errors import InvalidInput, Issue
from core.library import load_profile
from core.machine import load_machine
from core.profile import (
    MAX_DURATION_S,
    MAX_SEGMENTS,
    MAX_TABLE_POINTS,
    Profile,
    check_against,
    evaluate,
    parse_profile_csv,
    parse_profile_json,
    piecewise,
    segment_at,
)

DESIGN_EXAMPLE = {
    "name": "ROR 9 G",
    "description": "rapid onset run",
    "machine": "cfs",
    "baseline_g": 1.4,
    "gy": 0.0,
    "gx": 0.0,
    "yaw_rate_deg_s": 0.0,
    "segments": [
        {"type": "ramp", "to_g": 9.0, "rate_g_s": 6.0},
        {"type": "hold", "duration_s": 15.0},
        {"type": "ramp", "to_g": 1.4, "rate_g_s": 2.0},
        {"type": "table", "t_s": [0.0, 2.0, 4.0], "g": [1.4, 3.0, 2.0]},
    ],
}


def parse(data: dict) -> Profile:
    return parse_profile_json(json.dumps(data), source="test.json")


def refusal(data: dict | str, *, csv: bool = False) -> list[Issue]:
    text = data if isinstance(data, str) else json.dumps(data)
    with pytest.raises(InvalidInput) as err:
        if csv:
            parse_profile_csv(text, name="csv", source="test.csv")
        else:
            parse_profile_json(text, source="test.json")
    assert err.value.issues, "a refusal must say why"
    return err.value.issues


def same(a: object, b: object) -> bool:
    """Equal, and a boolean only equals a boolean (True is not the number 1 here)."""
    return a == b and isinstance(a, bool) == isinstance(b, bool)


def edited(**changes) -> dict:
    data = json.loads(json.dumps(DESIGN_EXAMPLE))
    data.update(changes)
    return data


# Generated valid profiles, with their meaning computed here independently of core.profile.


@st.composite
def valid_profiles(draw) -> tuple[dict, list[float], list[float]]:
    """A valid profile dict, each segment's duration, and the G at each segment's end."""
    baseline = draw(st.floats(1.05, 4.0))
    gy = draw(st.sampled_from([0.0, 0.25, -0.5]))
    gx = draw(st.sampled_from([0.0, 0.1]))
    current, segments, durations, ends = baseline, [], [], []
    for _ in range(draw(st.integers(1, 6))):
        kind = draw(st.sampled_from(["ramp", "hold", "table"]))
        if kind == "ramp":
            to_g = draw(st.floats(1.05, 12.0).filter(lambda g, c=current: abs(g - c) > 1e-6))
            rate = draw(st.floats(0.05, 20.0))
            segments.append({"type": "ramp", "to_g": to_g, "rate_g_s": rate})
            durations.append(abs(to_g - current) / rate)
            current = to_g
        elif kind == "hold":
            duration = draw(st.floats(0.001, 300.0))
            segments.append({"type": "hold", "duration_s": duration})
            durations.append(duration)
        else:
            steps = draw(st.lists(st.floats(0.01, 20.0), min_size=1, max_size=6))
            t = [0.0]
            for step in steps:
                t.append(t[-1] + step)
            n = len(steps)
            g = [current, *draw(st.lists(st.floats(1.05, 12.0), min_size=n, max_size=n))]
            table = {"type": "table", "t_s": t, "g": g}
            if draw(st.booleans()):
                inner = draw(st.lists(st.floats(-2.0, 2.0), min_size=n - 1, max_size=n - 1))
                table["gy"] = [gy, *inner, gy]
            segments.append(table)
            durations.append(t[-1])
            current = g[-1]
        ends.append(current)
    data = {
        "name": draw(st.text(min_size=1, max_size=20)),
        "description": draw(st.text(max_size=40)),
        "machine": draw(st.sampled_from(["cfs", "sdt", None])),
        "baseline_g": baseline,
        "gy": gy,
        "gx": gx,
        "segments": segments,
    }
    if data["machine"] != "cfs":
        data["yaw_rate_deg_s"] = draw(st.sampled_from([0.0, 4.0, -12.5]))
    if data["machine"] is None:
        del data["machine"]
    return data, durations, ends


@settings(max_examples=150, deadline=None)
@given(valid_profiles())
def test_json_round_trip(case):
    data, _, _ = case
    profile = parse(data)
    again = parse_profile_json(profile.to_json(), source="round trip")
    assert again == profile
    assert again.baseline_g == data["baseline_g"]
    assert len(again.segments) == len(data["segments"])
    assert json.loads(again.to_json()) == json.loads(profile.to_json())


@settings(max_examples=150, deadline=None)
@given(valid_profiles(), st.sampled_from([0.5, 1.0, 2.0]))
def test_piecewise_durations_and_knots_match_the_segments(case, return_rate):
    data, durations, ends = case
    pw = piecewise(parse(data), return_rate_g_s=return_rate)
    baseline = data["baseline_g"]
    back = abs(ends[-1] - baseline) / return_rate if abs(ends[-1] - baseline) > 1e-9 else 0.0
    assert pw.duration == pytest.approx(sum(durations) + back, rel=1e-12, abs=1e-9)
    assert pw.t[0] == 0 and np.all(np.diff(pw.t) > 0)
    assert len(pw.segment) == len(pw.t) - 1
    # The G at each segment's end, read at the end time computed here.
    seg_end_times = np.cumsum(durations)
    g, _, _ = evaluate(pw, seg_end_times)
    np.testing.assert_allclose(g, ends, atol=1e-9)
    assert evaluate(pw, pw.duration)[0] == pytest.approx(baseline)
    every_g = [baseline]
    for seg in data["segments"]:
        every_g += [seg["to_g"]] if seg["type"] == "ramp" else seg.get("g", [])
    assert pw.peak_g == max(every_g)
    # Ramps are straight: halfway through, G is halfway.
    start_g, start_t = baseline, 0.0
    for i, (seg, duration, end) in enumerate(zip(data["segments"], durations, ends, strict=True)):
        mid = start_t + duration / 2
        assert segment_at(pw, mid) == i
        if seg["type"] == "ramp":
            assert evaluate(pw, mid)[0] == pytest.approx((start_g + end) / 2, abs=1e-9)
        elif seg["type"] == "hold":
            assert evaluate(pw, mid)[0] == pytest.approx(start_g, abs=1e-12)
        start_g, start_t = end, start_t + duration
    if back:
        assert segment_at(pw, start_t + back / 2) == len(data["segments"])
    assert set(np.unique(pw.segment)) <= set(range(len(data["segments"]) + 1))


def test_design_example_knots_by_hand():
    pw = piecewise(parse(DESIGN_EXAMPLE), return_rate_g_s=1.0)
    up, hold, down = 7.6 / 6, 15.0, 7.6 / 2
    t0 = up + hold + down
    np.testing.assert_allclose(
        pw.t, [0, up, up + hold, t0, t0 + 2, t0 + 4, t0 + 4 + 0.6], rtol=1e-12
    )
    np.testing.assert_allclose(pw.g, [1.4, 9, 9, 1.4, 3, 2, 1.4])
    assert list(pw.segment) == [0, 1, 2, 3, 3, 4]
    assert pw.peak_g == 9.0
    assert pw.duration == pytest.approx(t0 + 4.6)
    assert evaluate(pw, up / 2)[0] == pytest.approx(1.4 + 7.6 / 2)
    assert list(segment_at(pw, [-0.1, 0.0, up, pw.duration, pw.duration + 1])) == [-1, 0, 1, 4, -1]
    assert not pw.t.flags.writeable


def test_piecewise_carries_a_tables_gy_gx():
    data = edited(
        gy=0.2,
        segments=[
            {"type": "table", "t_s": [0, 1, 3], "g": [1.4, 2.0, 2.5], "gy": [0.2, 0.8, 0.2]},
            {"type": "hold", "duration_s": 1.0},
        ],
    )
    pw = piecewise(parse(data), return_rate_g_s=0.5)
    np.testing.assert_allclose(pw.gy, [0.2, 0.8, 0.2, 0.2, 0.2])
    np.testing.assert_allclose(pw.gx, 0.0)
    _, gy, _ = evaluate(pw, [0.5, 2.0])
    np.testing.assert_allclose(gy, [0.5, 0.5])
    assert pw.t[-1] == pytest.approx(4.0 + 1.1 / 0.5)


def test_piecewise_needs_a_positive_return_rate():
    with pytest.raises(ValueError, match="return_rate_g_s"):
        piecewise(parse(DESIGN_EXAMPLE), return_rate_g_s=0.0)


# Parsers never raise anything but InvalidInput.

_json_values = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner),
    max_leaves=12,
)


def parses_or_refuses(call) -> None:
    try:
        result = call()
    except InvalidInput as exc:
        assert exc.issues
        str(exc)
        for issue in exc.issues:
            json.dumps(issue.to_dict())
    else:
        assert isinstance(result, Profile)


@settings(max_examples=300, deadline=None)
@given(st.text() | st.binary())
def test_arbitrary_input_is_refused_cleanly(data):
    parses_or_refuses(lambda: parse_profile_json(data, source="fuzz"))
    parses_or_refuses(lambda: parse_profile_csv(data, name="fuzz", source="fuzz"))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid_profiles(), st.data())
def test_a_valid_profile_with_one_value_replaced_is_refused_cleanly(case, more):
    data, _, _ = case
    where = data
    if more.draw(st.booleans()):
        where = more.draw(st.sampled_from(data["segments"]))
    key = more.draw(st.sampled_from(sorted(where)))
    where[key] = more.draw(_json_values)
    parses_or_refuses(lambda: parse_profile_json(json.dumps(data), source="fuzz"))


@pytest.mark.parametrize(
    "text",
    [
        "[" * 100_000,
        '{"a":' * 100_000,
        '{"name": "x", "baseline_g": 1.4, "segments": ' + "[" * 900 + "]" * 900 + "}",
        '{"name": "x", "baseline_g": ' + "9" * 5000 + ', "segments": []}',
        '{"name": "x", "baseline_g": 1' + "0" * 400 + ', "segments": []}',
        '{"name": "x", "baseline_g": 1e999, "segments": []}',
        '{"name": "x", "baseline_g": NaN, "segments": []}',
        '{"name": "x", "baseline_g": -Infinity, "segments": []}',
        "\x00\x00",
        "",
        "null",
        "[]",
        '"profile"',
    ],
)
def test_hostile_json_is_refused_cleanly(text):
    with pytest.raises(InvalidInput):
        parse_profile_json(text, source="hostile")


def test_nan_and_inf_name_the_field():
    for token, shown in (("NaN", "nan"), ("Infinity", "inf"), ("1e999", "inf")):
        text = json.dumps(DESIGN_EXAMPLE).replace('"rate_g_s": 2.0', f'"rate_g_s": {token}')
        (issue,) = refusal(text)
        assert issue.field == "segments[2].rate_g_s"
        assert str(issue.value) == shown
        assert "finite" in issue.rule
        assert issue.to_dict()["value"] == shown


# Each invalid JSON case: located field, value and rule.


def segments_with(index: int, **changes) -> dict:
    data = edited()
    data["segments"][index].update(changes)
    return data


@pytest.mark.parametrize(
    ("data", "field", "value", "words"),
    [
        (edited(version=2), "version", 2, "1"),
        (edited(version=True), "version", True, "number 1"),
        (edited(baseline_g=1.0), "baseline_g", 1.0, "greater than 1"),
        (edited(baseline_g="1.4"), "baseline_g", "1.4", "valid number"),
        (edited(machine="f16"), "machine", "f16", "'cfs' or 'sdt'"),
        (edited(name=""), "name", "", "at least 1 character"),
        (edited(speed=3), "speed", 3, "not permitted"),
        (edited(yaw_rate_deg_s=5.0), "yaw_rate_deg_s", 5.0, "no yaw axis"),
        (segments_with(0, rate_g_s=0.0), "segments[0].rate_g_s", 0.0, "greater than 0"),
        (segments_with(0, rate_g_s=-6.0), "segments[0].rate_g_s", -6.0, "greater than 0"),
        (segments_with(0, to_g=0.5), "segments[0].to_g", 0.5, "greater than 1"),
        (segments_with(0, to_g=True), "segments[0].to_g", True, "valid number"),
        (segments_with(0, to_g=1.4), "segments[0].to_g", 1.4, "zero-length ramp"),
        (segments_with(0, hold_s=3), "segments[0].hold_s", 3, "not permitted"),
        (segments_with(1, duration_s=0), "segments[1].duration_s", 0, "greater than or equal"),
        (segments_with(1, duration_s=1e-7), "segments[1].duration_s", 1e-7, "to 0.000001"),
        (segments_with(0, rate_g_s=1e300), "segments[0].rate_g_s", 1e300, "a jump, not a ramp"),
        (segments_with(1, type="pause"), "segments[1]", None, "does not match"),
        (segments_with(3, t_s=[0.5, 2, 4]), "segments[3].t_s[0]", 0.5, "must be 0"),
        (segments_with(3, t_s=[0, 2, 2]), "segments[3].t_s[2]", 2, "strictly increase"),
        (segments_with(3, t_s=[0, 3, 2]), "segments[3].t_s[2]", 2, "strictly increase"),
        (segments_with(3, t_s=[0, 1, 1 + 1e-7]), "segments[3].t_s[2]", 1 + 1e-7, "1e-06 s above"),
        (segments_with(3, g=[1.4, 3.0]), "segments[3].g", None, "one per time"),
        (segments_with(3, g=[1.5, 3.0, 2.0]), "segments[3].g[0]", 1.5, "current G (1.4)"),
        (segments_with(3, g=[1.4, 3.0, 0.9]), "segments[3].g[2]", 0.9, "greater than 1"),
        (segments_with(3, gy=[0.0, 0.5]), "segments[3].gy", None, "one per time"),
        (segments_with(3, gy=[0.3, 0.5, 0.0]), "segments[3].gy[0]", 0.3, "start at the"),
        (segments_with(3, gx=[0.0, 0.5, 0.2]), "segments[3].gx[2]", 0.2, "end at the"),
        (segments_with(3, t_s=[0]), "segments[3].t_s", None, "at least 2"),
        (segments_with(3, t_s=[0, 1]), "segments[3].g", None, "has 3 values and t_s has 2"),
        (edited(segments=[]), "segments", None, "at least one segment"),
        (edited(segments=[{"to_g": 3}]), "segments[0]", None, "discriminator 'type'"),
        (edited(segments=[7]), "segments[0]", 7, "valid dictionary"),
    ],
)
def test_each_invalid_json_case_is_located(data, field, value, words):
    issues = refusal(data)
    found = [i for i in issues if i.field == field]
    assert found, f"no issue at {field}: {issues}"
    assert any(words in i.rule for i in found), found
    if value is not None:
        assert any(same(i.value, value) for i in found), found


def test_every_problem_of_a_file_is_reported():
    data = edited(baseline_g=0.9, colour="red")
    data["segments"][0]["rate_g_s"] = -1
    data["segments"][1]["duration_s"] = "long"
    data["segments"][3]["t_s"] = [0, 3, 2, 1]
    data["segments"][3]["g"] = [1.4, 3, 2, 2]
    fields = {i.field for i in refusal(data)}
    assert {
        "baseline_g",
        "colour",
        "segments[0].rate_g_s",
        "segments[1].duration_s",
        "segments[3].t_s[2]",
        "segments[3].t_s[3]",
    } <= fields


def test_every_walk_problem_is_reported():
    data = edited()
    data["segments"][2]["to_g"] = 9.0
    data["segments"][3]["g"][0] = 2.0
    issues = refusal(data)
    assert [(i.field, i.value) for i in issues] == [
        ("segments[2].to_g", 9.0),
        ("segments[3].g[0]", 2.0),
    ]
    assert "current G (9)" in issues[1].rule


def test_json_syntax_errors_are_located_by_line_and_column():
    (issue,) = refusal('{\n  "name": "x",\n  "baseline_g": 1.4,,\n}')
    assert issue.field == "line 3, column 21"  # the second comma
    assert "not valid JSON" in issue.rule
    (issue,) = refusal("[1, 2]")
    assert issue.field == "(root)" and "JSON object" in issue.rule


def test_bytes_and_a_byte_order_mark_are_accepted():
    text = json.dumps(DESIGN_EXAMPLE)
    want = parse(DESIGN_EXAMPLE)
    assert parse_profile_json(text.encode(), source="b") == want
    assert parse_profile_json(b"\xef\xbb\xbf" + text.encode(), source="b") == want
    assert parse_profile_json("\ufeff" + text, source="b") == want
    with pytest.raises(InvalidInput, match="UTF-8"):
        parse_profile_json(text.encode("utf-16"), source="b")


def test_constructing_a_profile_directly_runs_the_same_checks():
    data = segments_with(0, to_g=1.4)
    with pytest.raises(ValidationError, match="zero-length ramp"):
        Profile(**data)


def test_a_long_list_of_problems_is_capped_and_counted():
    n = 500
    data = edited(segments=[{"type": "table", "t_s": [0.0] * n, "g": [1.4] * n}])
    issues = refusal(data)
    assert len(issues) == 101
    assert issues[-1].field == "(more)" and issues[-1].value == n - 1 - 100


# Structural bounds, at and just past each limit.


def alternating_ramps(n: int) -> list[dict]:
    return [{"type": "ramp", "to_g": 2.0 if k % 2 == 0 else 1.4, "rate_g_s": 1.0} for k in range(n)]


def test_segment_count_limit():
    assert len(parse(edited(segments=alternating_ramps(MAX_SEGMENTS))).segments) == MAX_SEGMENTS
    issues = refusal(edited(segments=alternating_ramps(MAX_SEGMENTS + 1)))
    assert [i.field for i in issues] == ["segments"]
    assert "at most 1000" in issues[0].rule


def table(n: int, dt: float = 0.01) -> dict:
    return {"type": "table", "t_s": [k * dt for k in range(n)], "g": [1.4] * n}


def test_table_point_limit_counts_every_table():
    first = 60_000
    ok = parse(edited(segments=[table(first), table(MAX_TABLE_POINTS - first)]))
    assert sum(len(s.t_s) for s in ok.segments) == MAX_TABLE_POINTS
    issues = refusal(edited(segments=[table(first), table(MAX_TABLE_POINTS - first + 1)]))
    assert [(i.field, i.value) for i in issues] == [("segments", MAX_TABLE_POINTS + 1)]
    assert "at most 100000" in issues[0].rule


def test_duration_limit():
    hold = {"type": "hold", "duration_s": MAX_DURATION_S / 2}
    assert piecewise(parse(edited(segments=[hold, hold])), return_rate_g_s=1).duration == 7200
    past = {"type": "hold", "duration_s": 1e-6}
    issues = refusal(edited(segments=[hold, hold, past]))
    assert [i.field for i in issues] == ["segments"]
    assert issues[0].value == pytest.approx(7200 + 1e-6)
    assert "2 h" in issues[0].rule

    # A ramp lasts |to_g - current| / rate: 7.6 G down at 7.6 / 3600.01 G/s is 3600.01 s.
    def slow(seconds: float) -> dict:
        down = {"type": "ramp", "to_g": 1.4, "rate_g_s": 7.6 / seconds}
        return edited(baseline_g=9.0, segments=[down, hold])

    assert parse(slow(3599.99)).segments[0].to_g == 1.4
    (issue,) = refusal(slow(3600.01))
    assert issue.value == pytest.approx(7200.01)


def test_a_long_table_at_the_point_limit_is_fast_enough_to_parse():
    data = edited(segments=[table(MAX_TABLE_POINTS)])
    pw = piecewise(parse(data), return_rate_g_s=1.0)
    assert len(pw.t) == MAX_TABLE_POINTS
    assert pw.duration == pytest.approx((MAX_TABLE_POINTS - 1) * 0.01)


# Machine-dependent checks.


CFS, SDT = load_machine("cfs"), load_machine("sdt")


def cfs_profile(*segments: dict, **top) -> Profile:
    data = {"name": "t", "machine": "cfs", "baseline_g": 1.4, "segments": list(segments)}
    data.update(top)
    return parse(data)


def ramp(to_g: float, rate: float) -> dict:
    return {"type": "ramp", "to_g": to_g, "rate_g_s": rate}


@pytest.mark.parametrize(
    ("profile", "machine", "field", "value", "rule"),
    [
        (
            cfs_profile(ramp(9, 7.5)),
            CFS,
            "segments[0].rate_g_s",
            7.5,
            "7.5 G/s is above this machine's max onset of 6 G/s",
        ),
        (
            cfs_profile(ramp(10.5, 6)),
            CFS,
            "segments[0].to_g",
            10.5,
            "10.5 G is above this machine's max G of 10 G",
        ),
        (
            cfs_profile(ramp(3, 1), baseline_g=1.05),
            CFS,
            "baseline_g",
            1.05,
            "1.05 G is below this machine's lowest baseline of 1.1 G",
        ),
        (
            cfs_profile(ramp(1.05, 1)),
            CFS,
            "segments[0].to_g",
            1.05,
            "1.05 G is below this machine's lowest controllable G of 1.1 G",
        ),
        (
            cfs_profile({"type": "table", "t_s": [0, 1, 2], "g": [1.4, 8.4, 2.0]}),
            CFS,
            "segments[0].g[1]",
            8.4,
            "7 G/s from g[0] is above this machine's max onset of 6 G/s",
        ),
        (
            cfs_profile({"type": "table", "t_s": [0, 1, 2], "g": [1.4, 6.4, 11.0]}),
            CFS,
            "segments[0].g[2]",
            11.0,
            "11 G is above this machine's max G of 10 G",
        ),
        (
            cfs_profile({"type": "table", "t_s": [0, 1, 2], "g": [1.4, 1.05, 1.4]}),
            CFS,
            "segments[0].g[1]",
            1.05,
            "1.05 G is below this machine's lowest controllable G of 1.1 G",
        ),
        (
            cfs_profile({"type": "table", "t_s": [0, 1, 1.5], "g": [1.4, 6.4, 1.4]}),
            CFS,
            "segments[0].g[2]",
            1.4,
            "10 G/s from g[1] is above this machine's max onset of 6 G/s",
        ),
        (
            cfs_profile(ramp(2, 0.5)),
            SDT,
            "machine",
            "cfs",
            "written for the kind 'cfs'; this machine (SDT-2.4) is of the kind 'sdt'",
        ),
        (
            cfs_profile(ramp(2, 0.5), machine=None, yaw_rate_deg_s=3.0),
            CFS,
            "yaw_rate_deg_s",
            3.0,
            "this machine (CFS-8) has no yaw axis",
        ),
        (
            cfs_profile(ramp(2, 0.5), machine="sdt", yaw_rate_deg_s=-130.0),
            SDT,
            "yaw_rate_deg_s",
            -130.0,
            "130 deg/s is above the yaw axis' max velocity of 120 deg/s",
        ),
        (
            # 1.2 s up at 0.5 G/s, 1.6 s hold, 1.2 s back at the SDT's 0.5 G/s: 4 s at 91 deg/s.
            cfs_profile(
                ramp(2, 0.5), {"type": "hold", "duration_s": 1.6}, machine="sdt", yaw_rate_deg_s=91
            ),
            SDT,
            "yaw_rate_deg_s",
            91,
            "yaws the gondola 364 deg in 4 s",
        ),
    ],
)
def test_check_against_names_the_limit(profile, machine, field, value, rule):
    issues = check_against(profile, machine)
    assert any(i.field == field and i.value == value and rule in i.rule for i in issues), issues


def test_check_against_accepts_exactly_the_limits():
    at_limits = cfs_profile(
        ramp(10.0, 6.0),
        {"type": "table", "t_s": [0, 1.5], "g": [10.0, 1.1]},
        ramp(1.4, 6.0),
        baseline_g=1.1,
    )
    assert check_against(at_limits, CFS) == []
    yaw = cfs_profile(ramp(2, 0.5), machine="sdt", yaw_rate_deg_s=-120.0)
    # 0.6 / 0.5 + 0.6 / 0.5 = 2.4 s at 120 deg/s: 288 deg, inside +-360.
    assert check_against(yaw, SDT) == []


def test_check_against_reports_every_problem():
    profile = cfs_profile(ramp(11, 8), ramp(1.05, 7), baseline_g=1.05, machine="sdt")
    fields = [i.field for i in check_against(profile, CFS)]
    assert fields == [
        "machine",
        "baseline_g",
        "segments[0].to_g",
        "segments[0].rate_g_s",
        "segments[1].to_g",
        "segments[1].rate_g_s",
    ]


# CSV profiles.


def test_csv_profile_becomes_one_table_from_its_baseline():
    profile = parse_profile_csv(
        "t_s,g,gx,gy\n0,1.4,0.1,0\n2,3,0.3,0.5\n5,2.5,0.1,0\n", name="curve", source="c.csv"
    )
    assert profile.name == "curve" and profile.baseline_g == 1.4
    assert (profile.gy, profile.gx) == (0.0, 0.1)
    (table,) = profile.segments
    assert table.t_s == (0, 2, 5) and table.g == (1.4, 3, 2.5)
    assert table.gy == (0, 0.5, 0) and table.gx == (0.1, 0.3, 0.1)
    pw = piecewise(profile, return_rate_g_s=1.0)
    assert pw.duration == pytest.approx(5 + 1.1)


def test_csv_tolerates_bom_crlf_quotes_spaces_and_trailing_blank_lines():
    want = parse_profile_csv("t_s,g\n0,1.4\n1,2\n", name="c", source="c.csv")
    for text in (
        "\ufefft_s,g\r\n0,1.4\r\n1,2\r\n\r\n",
        '"t_s", "g"\n 0 , 1.4\n1,2.0\n   \n\n',
        b"\xef\xbb\xbft_s,g\n0,1.4\n1,2\n",
    ):
        assert parse_profile_csv(text, name="c", source="c.csv") == want


@pytest.mark.parametrize(
    ("text", "field", "value", "words"),
    [
        ("", "line 1", None, "empty"),
        ("0,1.4\n1,2\n", "line 1", "0", "unknown column"),
        ("t_s,gz\n0,1.4\n1,2\n", "line 1", None, "no g column"),
        ("time,g\n0,1.4\n1,2\n", "line 1", None, "no t_s column"),
        ("t_s,g,g\n0,1.4,1\n1,2,2\n", "line 1", "g", "twice"),
        ("t_s,g\n0,1.4\n1,two\n", "line 3: g", "two", "not a number"),
        ("t_s,g\n0,1.4\n1,1_5\n", "line 3: g", "1_5", "not a number"),
        ("t_s,g\n0,1.4\n1,NaN\n", "line 3: g", "NaN", "finite"),
        ("t_s,g\n0,1.4\n-inf,2\n", "line 3: t_s", "-inf", "finite"),
        ("t_s,g\n0,1.4\n1,1e999\n", "line 3: g", "1e999", "finite"),
        ("t_s,g\n0,1.4\n1,2,3\n", "line 3", "1,2,3", "has 3 fields, the header 2"),
        ("t_s,g\n0,1.4\n1\n2,2\n", "line 3", "1", "has 1 fields"),
        ("t_s,g\n0,1.4\n\n2,2\n", "line 3", None, "blank line"),
        ("t_s,g\n0.5,1.4\n1,2\n", "line 2: t_s", 0.5, "must be 0"),
        ("t_s,g\n0,1.4\n1,2\n1,3\n", "line 4: t_s", 1.0, "strictly increase"),
        ("t_s,g\n0,1.4\n2,2\n1,3\n", "line 4: t_s", 1.0, "strictly increase"),
        ("t_s,g\n0,1.0\n1,2\n", "line 2: g", 1.0, "greater than 1"),
        ("t_s,g\n0,1.4\n1,0.9\n", "line 3: g", 0.9, "greater than 1"),
        ("t_s,g,gy\n0,1.4,0\n1,2,0.4\n", "line 3: gy", 0.4, "end at the profile's gy"),
        ("t_s,g\n0,1.4\n", "(file)", None, "at least 2"),
        ("t_s,g\n", "(file)", None, "at least 2"),
    ],
)
def test_each_invalid_csv_case_is_located(text, field, value, words):
    issues = refusal(text, csv=True)
    found = [i for i in issues if i.field == field]
    assert found, f"no issue at {field}: {issues}"
    assert any(words in i.rule for i in found), found
    if value is not None:
        assert any(i.value == value for i in found), found


def test_every_problem_of_a_csv_is_reported():
    text = "t_s,g\n0,1.4\n1,x\n2,nan\n3,2,1\n4,0.5\n4,2\n6,inf\n\n"
    fields = {i.field for i in refusal(text, csv=True)}
    assert fields == {"line 3: g", "line 4: g", "line 5", "line 6: g", "line 7: t_s", "line 8: g"}


def test_csv_rows_past_the_point_limit_are_refused():
    rows = "\n".join(f"{k * 0.01!r},1.4" for k in range(MAX_TABLE_POINTS + 1))
    issues = refusal("t_s,g\n" + rows, csv=True)
    assert [(i.field, i.value) for i in issues] == [("(file)", MAX_TABLE_POINTS + 1)]


@st.composite
def csv_tables(draw) -> tuple[list[str], list[list[float]]]:
    extra = draw(st.permutations(["gy", "gx"]))[: draw(st.integers(0, 2))]
    columns = ["t_s", "g", *extra]
    n = draw(st.integers(2, 30))
    t = [0.0]
    for step in draw(st.lists(st.floats(1e-3, 50.0), min_size=n - 1, max_size=n - 1)):
        t.append(t[-1] + step)
    cols = {"t_s": t, "g": draw(st.lists(st.floats(1.001, 15.0), min_size=n, max_size=n))}
    for name in columns[2:]:
        inner = draw(st.lists(st.floats(-3, 3), min_size=n, max_size=n))
        cols[name] = [*inner[:-1], inner[0]]
    return columns, [[cols[c][k] for c in columns] for k in range(n)]


def write_csv(columns: list[str], rows: list[list[float]]) -> str:
    return "\n".join([",".join(columns), *(",".join(repr(v) for v in row) for row in rows)]) + "\n"


def csv_of(profile: Profile) -> str:
    """This test's own writer: a CSV profile from a single-table profile."""
    (seg,) = profile.segments
    columns = ["t_s", "g"] + [c for c in ("gy", "gx") if getattr(seg, c) is not None]
    rows = [[getattr(seg, c)[k] for c in columns] for k in range(len(seg.t_s))]
    return write_csv(columns, rows)


@settings(max_examples=150, deadline=None)
@given(csv_tables())
def test_csv_round_trip(case):
    columns, rows = case
    profile = parse_profile_csv(write_csv(columns, rows), name="gen", source="gen.csv")
    assert profile.baseline_g == rows[0][1]
    (seg,) = profile.segments
    for j, name in enumerate(columns):
        assert list(getattr(seg, name)) == [row[j] for row in rows]
    again = parse_profile_csv(csv_of(profile), name="gen", source="again.csv")
    assert again == profile
    assert parse_profile_json(profile.to_json(), source="json") == profile


# Loading by name or file.


def test_load_profile_from_a_built_in_and_from_files(tmp_path):
    assert load_profile("ror-9g").name == "ROR 9 G"
    path = tmp_path / "run.json"
    path.write_text(json.dumps(DESIGN_EXAMPLE))
    assert load_profile(str(path)) == parse(DESIGN_EXAMPLE)
    assert load_profile(path) == parse(DESIGN_EXAMPLE)
    csv_path = tmp_path / "curve.CSV"
    csv_path.write_text("t_s,g\n0,1.4\n3,2\n")
    assert load_profile(str(csv_path)).name == "curve"


def test_load_profile_refuses_unknown_names_and_unreadable_files(tmp_path):
    with pytest.raises(InvalidInput, match="ror-9g") as err:
        load_profile("ror-10g")
    assert err.value.issues[0].value == "ror-10g"
    with pytest.raises(InvalidInput, match="cannot be read"):
        load_profile(str(tmp_path / "missing.json"))
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,g\n0,1.4\n1,x\n")
    with pytest.raises(InvalidInput, match=r"line 3: g = 'x'"):
        load_profile(str(bad))


def test_a_huge_csv_is_refused_by_its_row_count():
    rows = "t_s,g\n" + "".join(f"{i * 0.01},1.4\n" for i in range(1_000_000))
    with pytest.raises(InvalidInput) as err:
        parse_profile_csv(rows, name="huge", source="huge.csv")
    (issue,) = err.value.issues
    assert issue.field == "(file)" and issue.value == 1_000_000
    assert "at most 100000" in issue.rule
