"""SQLite storage: profiles, runs, and full-rate telemetry (exports, crashes, failing disks)."""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.store import (
    RUN_STATES,
    RunAlreadyEnded,
    Store,
    StoreError,
    StoreWriteError,
    UnknownProfile,
    UnknownRun,
    default_db_path,
    is_uploaded_profile_id,
)
from app.telemetry import Frame
from core.errors import InvalidInput
from core.library import builtin_ids
from core.machine import load_machine
from core.trajectory import PHASES, read_csv
from tests.unwritable import read_only

CFS = load_machine("cfs")
SDT = load_machine("sdt")
MACHINES = {"cfs": CFS, "sdt": SDT}
PERIOD = CFS.interpolation_period_s
REPO = Path(__file__).resolve().parents[1]


def frame_at(i: int, n_axes: int = 3) -> Frame:
    """A deterministic frame for tick i: values a child process and the test both rebuild."""
    t = i * PERIOD
    g = 1.4 + 8.0 * math.sin(i / 400.0) ** 2
    joints = tuple(math.sin(0.01 * i + k) * (k + 1) for k in range(n_axes))
    return Frame(
        seq=i,
        t=t,
        state="running",
        phase=PHASES[(i // 250) % len(PHASES)],
        segment=(i // 100) % 7 - 1,
        g_cmd=None if i % 5 == 0 else g + 1e-3 * math.cos(i),
        g=g,
        gx=math.sin(i * 0.37) * 1e-3,
        gy=math.cos(i * 0.11) * 1e-2,
        gz=g * 0.999,
        q_cmd=tuple(x + 1e-6 for x in joints),
        q=joints,
        dq=tuple(math.cos(0.01 * i + k) for k in range(n_axes)),
        ddq=tuple(-math.sin(0.01 * i + k) / 3.0 for k in range(n_axes)),
        w=(math.sin(i), math.cos(i), 1.0 / (i + 1)),
        coupling=(0.1 * math.sin(i), 0.0, -0.0),
        alarms=("following error roll",) if 300 <= i % 1000 < 320 else (),
    )


def bits(values) -> list[int]:
    """The float64 bit patterns: equality here is bit for bit (0.0 and -0.0 differ)."""
    return np.asarray(values, dtype=np.float64).view(np.uint64).tolist()


def assert_csv_is_frames(text: str, frames: list[Frame], n_axes: int) -> None:
    columns = read_csv(text)
    assert len(columns["t"]) == len(frames)
    assert columns["phase"] == [f.phase or "" for f in frames]
    expected = {
        "t": [f.t for f in frames],
        "segment": [f.segment for f in frames],
        "g": [f.g for f in frames],
        "gx": [f.gx for f in frames],
        "gy": [f.gy for f in frames],
        "gz": [f.gz for f in frames],
    }
    for k in range(n_axes):
        for name in ("q", "dq", "ddq"):
            expected[f"{name}{k + 1}"] = [getattr(f, name)[k] for f in frames]
    for k, axis in enumerate("xyz"):
        expected[f"w{axis}"] = [f.w[k] for f in frames]
    for name, values in expected.items():
        assert bits(columns[name]) == bits(values), name
    commanded = [f.g_cmd for f in frames]
    assert np.isnan(columns["g_cmd"]).tolist() == [c is None for c in commanded]
    assert bits([c for c in columns["g_cmd"] if not np.isnan(c)]) == bits(
        [c for c in commanded if c is not None]
    )


def assert_series_is_frames(series, frames: list[Frame]) -> None:
    """Every field of every frame, read back as arrays."""
    assert len(series) == len(frames)
    assert series.seq.tolist() == [f.seq for f in frames]
    assert series.state_names() == [f.state for f in frames]
    assert series.phase_names() == [f.phase for f in frames]
    assert series.segment.tolist() == [f.segment for f in frames]
    for name in ("t", "g"):
        assert bits(getattr(series, name)) == bits([getattr(f, name) for f in frames]), name
    assert bits(series.felt) == bits([(f.gx, f.gy, f.gz) for f in frames])
    for name in ("q", "dq", "ddq", "q_cmd", "w", "coupling"):
        assert bits(getattr(series, name)) == bits([getattr(f, name) for f in frames]), name
    assert np.isnan(series.g_cmd).tolist() == [f.g_cmd is None for f in frames]


def record(store: Store, frames: list[Frame], machine=CFS, **run) -> int:
    """A run holding exactly these frames (recorder closed, run still open)."""
    run_id = store.create_run(
        run.get("trainee", "Lt. Test"),
        run.get("profile_id", "ror-9g"),
        '{"name": "ROR 9 G"}',
        machine,
        started_by="instructor",
    )
    with store.recorder(run_id, flush_interval_s=0.05) as recorder:
        for frame in frames:
            assert recorder.append(frame)
    assert recorder.status().frames_written == len(frames)
    return run_id


@pytest.fixture
def store(tmp_path):
    with Store(tmp_path / "data" / "console.db") as s:
        yield s


@pytest.fixture(scope="module")
def shared_store(tmp_path_factory):
    with Store(tmp_path_factory.mktemp("store") / "console.db") as s:
        yield s


# Telemetry round trips.

finite = st.floats(allow_nan=False, allow_infinity=False)


def frames_strategy(n_axes: int):
    joints = st.tuples(*[finite] * n_axes)
    vector = st.tuples(finite, finite, finite)
    return st.builds(
        Frame,
        seq=st.integers(-(2**63), 2**63 - 1),
        t=finite,
        state=st.sampled_from(RUN_STATES),
        phase=st.sampled_from((*PHASES, None)),
        segment=st.integers(-(2**31), 2**31 - 1),
        g_cmd=st.none() | finite,
        g=finite,
        gx=finite,
        gy=finite,
        gz=finite,
        q_cmd=joints,
        q=joints,
        dq=joints,
        ddq=joints,
        w=vector,
        coupling=vector,
        alarms=st.lists(st.text(max_size=12), max_size=3).map(tuple),
    )


@pytest.mark.parametrize("kind", ["cfs", "sdt"])
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_any_frames_come_back_bit_for_bit_in_csv_and_series(shared_store, kind, data):
    machine = MACHINES[kind]
    frames = data.draw(st.lists(frames_strategy(machine.n_axes), max_size=30))
    run_id = record(shared_store, frames, machine)
    chunks = list(shared_store.telemetry_csv(run_id, chunk_frames=7))
    assert_csv_is_frames("".join(chunks), frames, machine.n_axes)
    assert_series_is_frames(shared_store.run_series(run_id), frames)
    # Alarms: each change of the active set, at the frame where it happens.
    expected, current = [], ()
    for i, frame in enumerate(frames):
        if tuple(frame.alarms) != current:
            current = tuple(frame.alarms)
            expected.append((i, frame.t, current))
    assert [(c.frame, c.t, c.alarms) for c in shared_store.run_alarms(run_id)] == expected


def test_a_long_run_exports_in_chunks_with_one_header(store):
    frames = [frame_at(i) for i in range(5000)]
    run_id = record(store, frames)
    chunks = list(store.telemetry_csv(run_id, chunk_frames=1000))
    assert len(chunks) > 1
    assert all(not c.startswith("t,") for c in chunks[1:])
    assert_csv_is_frames("".join(chunks), frames, 3)
    header = chunks[0].partition("\n")[0]
    assert header == (
        "t,phase,segment,g_cmd,g,gx,gy,gz,q1,q2,q3,dq1,dq2,dq3,ddq1,ddq2,ddq3,wx,wy,wz"
    )
    commanded = read_csv("".join(store.telemetry_csv(run_id, commanded=True)))
    assert bits(commanded["q2_cmd"]) == bits([f.q_cmd[1] for f in frames])


def test_an_empty_run_exports_just_the_header(store):
    run_id = record(store, [])
    assert list(store.telemetry_csv(run_id)) == [
        "t,phase,segment,g_cmd,g,gx,gy,gz,q1,q2,q3,dq1,dq2,dq3,ddq1,ddq2,ddq3,wx,wy,wz\n"
    ]
    assert len(store.run_series(run_id, max_points=10)) == 0


def test_unknown_run_is_refused_before_streaming(store):
    with pytest.raises(UnknownRun, match="no run has the id 99"):
        store.telemetry_csv(99)
    for call in (store.get_run, store.run_series, store.run_alarms, store.recorder):
        with pytest.raises(KeyError):
            call(99)


# Summary figures.


def independent_summary(frames: list[Frame]) -> dict:
    g = [f.g for f in frames]
    return {
        "frames": len(frames),
        "peak_g": max(g) if g else None,
        "above_4g_s": sum(1 for x in g if x > 4.0) * PERIOD,
        "above_6g_s": sum(1 for x in g if x > 6.0) * PERIOD,
        "above_8g_s": sum(1 for x in g if x > 8.0) * PERIOD,
        "duration_s": len(frames) * PERIOD,
        "last_t": frames[-1].t if frames else None,
    }


def assert_summary_is(summary, frames: list[Frame]) -> None:
    for name, want in independent_summary(frames).items():
        got = getattr(summary, name)
        assert got == (None if want is None else pytest.approx(want, rel=1e-12)), name


@settings(max_examples=30, deadline=None)
@given(g=st.lists(st.sampled_from([1.0, 3.9, 4.0, 4.0000001, 6.0, 6.5, 8.0, 9.2]) | finite))
def test_summary_figures_equal_an_independent_count(shared_store, g):
    frames = [frame_at(i) for i in range(len(g))]
    frames = [replace(f, g=x) for f, x in zip(frames, g, strict=True)]
    run_id = record(shared_store, frames)
    summary = shared_store.get_run(run_id).summary
    assert_summary_is(summary, frames)
    assert summary.frames_lost == 0


def test_summary_is_current_while_recording(store):
    frames = [frame_at(i) for i in range(4000)]
    run_id = store.create_run("Lt. Test", "ror-9g", "{}", CFS, started_by="instructor")
    recorder = store.recorder(run_id, flush_interval_s=0.05)
    for frame in frames[:3000]:
        recorder.append(frame)
    deadline = time.monotonic() + 5.0
    while recorder.status().frames_written < 3000 and time.monotonic() < deadline:
        time.sleep(0.01)
    summary = store.get_run(run_id).summary
    assert_summary_is(summary, frames[:3000])
    assert independent_summary(frames[:3000])["above_8g_s"] > 0
    for frame in frames[3000:]:
        recorder.append(frame)
    recorder.close()
    summary = store.get_run(run_id).summary
    assert_summary_is(summary, frames)


# Decimated access.


def test_series_decimation_every_and_peak(store):
    frames = [frame_at(i) for i in range(3001)]
    run_id = record(store, frames)
    g = np.array([f.g for f in frames])

    every = store.run_series(run_id, max_points=100)
    assert len(every) <= 100 and every.stride == math.ceil(3001 / 100)
    assert every.frame.tolist() == list(range(0, 3001, every.stride))
    assert_series_is_frames(every, [frames[i] for i in every.frame])

    peak = store.run_series(run_id, max_points=100, pick="peak")
    assert len(peak) <= 100
    assert peak.g.max() == g.max()
    for position, value in zip(peak.frame.tolist(), peak.g.tolist(), strict=True):
        group = position // peak.stride
        assert value == g[group * peak.stride : (group + 1) * peak.stride].max()
    assert_series_is_frames(peak, [frames[i] for i in peak.frame])


def test_series_time_window(store):
    frames = [frame_at(i) for i in range(2000)]
    run_id = record(store, frames)
    window = store.run_series(run_id, start_s=2.0, end_s=3.5)
    inside = [f for f in frames if 2.0 <= f.t <= 3.5]
    assert_series_is_frames(window, inside)
    assert window.frame.tolist() == [f.seq for f in inside]
    assert len(store.run_series(run_id, start_s=2.0, end_s=3.5, max_points=20)) <= 20
    with pytest.raises(InvalidInput, match="end_s"):
        store.run_series(run_id, start_s=3.0, end_s=1.0)
    with pytest.raises(InvalidInput, match="max_points"):
        store.run_series(run_id, max_points=0)


# Runs.


def test_run_life_cycle_and_list_order(store):
    first = store.create_run(
        "Lt. A", "ror-9g", "{}", CFS, started_by="instructor", started_at="2026-05-09T07:00:00Z"
    )
    second = store.create_run(
        "Lt. B", "u-3", '{"name": "x"}', SDT, started_by="instructor",
        started_at="2026-05-09T09:30:00+02:00",
    )  # fmt: skip
    assert store.get_run(second).started_at == "2026-05-09T07:30:00.000Z"
    store.finish_run(first, "completed", ended_at="2026-05-09T07:01:00Z")
    store.finish_run(
        second, "aborted", ended_at="2026-05-09T07:31:00Z", aborted_by="observer",
        abort_reason="trainee reported grey-out",
    )  # fmt: skip
    store.set_notes(first, "good AGSM")
    store.set_notes(first, "good AGSM; repeat at 9 G next week")
    runs = store.list_runs()
    assert [r.id for r in runs] == [second, first]
    a = store.get_run(first)
    assert (a.outcome, a.ended_at, a.notes) == (
        "completed",
        "2026-05-09T07:01:00.000Z",
        "good AGSM; repeat at 9 G next week",
    )
    b = store.get_run(second)
    assert (b.outcome, b.aborted_by, b.abort_reason) == (
        "aborted",
        "observer",
        "trainee reported grey-out",
    )
    assert json.loads(b.machine_json) == SDT.to_contract() and b.machine_name == SDT.name
    assert store.list_runs(trainee="Lt. A")[0].id == first
    assert store.list_runs(limit=1, offset=1)[0].id == first
    assert runs[0].to_dict()["summary"]["frames"] == 0

    with pytest.raises(RunAlreadyEnded, match="already ended: completed"):
        store.finish_run(first, "aborted")
    with pytest.raises(RunAlreadyEnded):
        store.recorder(first)
    assert store.get_run(first).outcome == "completed"


def test_bad_run_input_names_the_field_and_changes_nothing(store):
    with pytest.raises(InvalidInput) as err:
        store.create_run(" ", "ror-9g", "[1, 2]", CFS, started_by="x", started_at="yesterday")
    fields = {issue.field for issue in err.value.issues}
    assert fields == {"trainee", "profile_json", "started_at"}
    with pytest.raises(InvalidInput, match="UTC offset"):
        store.create_run("A", "p", "{}", CFS, started_by="x", started_at="2026-05-09T07:00:00")
    assert store.list_runs() == []
    run_id = store.create_run(
        "A", "p", "{}", CFS, started_by="x", started_at="2026-05-09T07:00:00Z"
    )
    with pytest.raises(InvalidInput, match="outcome"):
        store.finish_run(run_id, "crashed")
    with pytest.raises(InvalidInput, match="before the start"):
        store.finish_run(run_id, "completed", ended_at="2026-05-09T06:00:00Z")
    with pytest.raises(InvalidInput, match="aborted_by"):
        store.finish_run(run_id, "completed", aborted_by="observer")
    with pytest.raises(UnknownRun):
        store.finish_run(run_id + 1, "completed")
    with pytest.raises(UnknownRun):
        store.set_notes(run_id + 1, "x")
    assert store.get_run(run_id).outcome is None


def test_mark_interrupted_closes_only_open_runs(store):
    done = store.create_run("A", "p", "{}", CFS, started_by="instructor")
    store.finish_run(done, "estopped")
    silent = store.create_run(
        "B", "p", "{}", CFS, started_by="instructor", started_at="2026-05-09T07:00:00Z"
    )
    recorded = record(store, [frame_at(i) for i in range(50)])
    assert store.mark_interrupted() == [silent, recorded]
    assert store.get_run(done).outcome == "estopped"
    assert store.get_run(silent).ended_at == "2026-05-09T07:00:00.000Z"
    run = store.get_run(recorded)
    assert run.outcome == "interrupted" and run.started_at <= run.ended_at
    assert store.mark_interrupted() == []


# Profiles.


def test_profiles_add_list_get_delete(store):
    text = '{"name": "Mine", "baseline_g": 1.4, "segments": []}'
    a = store.add_profile("Mine", text)
    b = store.add_profile("Table", '{"name": "Table"}', kind="csv", source="t_s,g\n0,1.4\n")
    assert a != b and is_uploaded_profile_id(a) and is_uploaded_profile_id(b)
    assert [p.id for p in store.list_profiles()] == [a, b]
    got = store.get_profile(b)
    assert (got.name, got.kind, got.profile_json, got.source) == (
        "Table",
        "csv",
        '{"name": "Table"}',
        "t_s,g\n0,1.4\n",
    )
    assert store.get_profile(a).source == text
    store.delete_profile(a)
    assert [p.id for p in store.list_profiles()] == [b]
    with pytest.raises(UnknownProfile, match="no uploaded profile has the id 'u-1'"):
        store.get_profile(a)
    with pytest.raises(KeyError):
        store.delete_profile(a)
    with pytest.raises(UnknownProfile):
        store.delete_profile("ror-9g")
    c = store.add_profile("Again", text)
    assert c not in (a, b), "a deleted id is never handed out again"


def test_uploaded_ids_never_look_like_builtins():
    ids = builtin_ids()
    assert ids and not any(is_uploaded_profile_id(i) for i in ids)


def test_bad_profile_input_is_located(store):
    with pytest.raises(InvalidInput) as err:
        store.add_profile("", "{not json", kind="yaml")
    assert {i.field for i in err.value.issues} == {"name", "profile_json", "kind"}
    with pytest.raises(InvalidInput, match="source"):
        store.add_profile("csv", "{}", kind="csv")
    assert store.list_profiles() == []


# The database file.


def test_database_settings_and_reopening(tmp_path):
    path = tmp_path / "a" / "b" / "console.db"
    with Store(path) as store:
        run_id = record(store, [frame_at(i) for i in range(10)])
    with contextlib.closing(sqlite3.connect(path)) as conn:
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert conn.execute("SELECT version FROM schema_version").fetchone()[0] == 1
    with Store(path) as store:
        assert store.writable and store.get_run(run_id).summary.frames == 10
        with pytest.raises(sqlite3.IntegrityError, match="FOREIGN KEY"):
            store._conn.execute("INSERT INTO telemetry VALUES (999, 0, 1, 0, 0, x'00', NULL)")
        assert store._conn.execute("PRAGMA synchronous").fetchone()[0] == 1  # NORMAL


def test_newer_or_foreign_databases_are_refused(tmp_path):
    newer = tmp_path / "newer.db"
    Store(newer).close()
    with contextlib.closing(sqlite3.connect(newer)) as conn:
        conn.execute("UPDATE schema_version SET version = 2")
        conn.commit()
    with pytest.raises(StoreError, match=r"schema version 2.*newer"):
        Store(newer)
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"not a database at all" * 100)
    with pytest.raises(StoreError, match="not usable"):
        Store(junk)


def test_default_path_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    assert default_db_path() == tmp_path / "centrifuge" / "console.db"
    monkeypatch.setenv("XDG_DATA_HOME", "relative/dir")
    assert default_db_path() == Path.home() / ".local/share/centrifuge/console.db"
    monkeypatch.delenv("XDG_DATA_HOME")
    assert default_db_path() == Path.home() / ".local/share/centrifuge/console.db"


# Crashes: kill -9 while recording.

CHILD = """
import sys, time
from app.store import Store
from core.machine import load_machine
from tests.test_store import frame_at

path, pace = sys.argv[1], float(sys.argv[2])
store = Store(path)
run_id = store.create_run("Lt. Crash", "ror-9g", "{}", load_machine("cfs"), started_by="instructor")
recorder = store.recorder(run_id, flush_interval_s=0.25, capacity=1_000_000)
print("run", run_id, flush=True)
start = time.perf_counter()
i = 0
while True:
    if pace:
        delay = start + i * pace - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    recorder.append(frame_at(i))
    if i % 20 == 0:
        print(i, flush=True)
    i += 1
"""


def run_and_kill(path: Path, *, pace: float, kill_after: int) -> tuple[int, int]:
    """Child records frames (one per `pace` s, 0 = flat out) and is SIGKILLed once it reports
    `kill_after` appended frames. Returns (run id, frames known appended at the kill)."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path), str(pace)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
        cwd=REPO,
    )
    try:
        run_id = int(child.stdout.readline().split()[1])
        appended = 0
        while appended < kill_after:
            line = child.stdout.readline()
            assert line, "the recording child died on its own"
            appended = int(line)
        child.send_signal(signal.SIGKILL)
        child.wait(10)
    finally:
        child.kill()
        child.stdout.close()
    assert child.returncode == -signal.SIGKILL
    return run_id, appended


def assert_intact_after_kill(path: Path, run_id: int) -> list:
    with contextlib.closing(sqlite3.connect(path)) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    with Store(path) as store:
        assert store.mark_interrupted() == [run_id]
        run = store.get_run(run_id)
        series = store.run_series(run_id)
        stored = len(series)
        # Whole batches in order from the first frame, and a summary that matches them exactly.
        assert series.seq.tolist() == list(range(stored))
        expected = [frame_at(i) for i in range(stored)]
        assert_series_is_frames(series, expected)
        assert_summary_is(run.summary, expected)
        assert run.outcome == "interrupted" and run.started_at <= run.ended_at
        return stored, run


def test_kill_9_in_real_time_loses_at_most_about_a_second(tmp_path):
    path = tmp_path / "console.db"
    run_id, appended = run_and_kill(path, pace=PERIOD, kill_after=400)
    stored, _ = assert_intact_after_kill(path, run_id)
    # 200 frames/s; the writer stores every 0.25 s.
    assert stored >= appended - 200, f"{stored} frames kept of at least {appended}"


def test_kill_9_while_the_writer_is_busy_leaves_whole_batches(tmp_path):
    path = tmp_path / "console.db"
    run_id, _ = run_and_kill(path, pace=0.0, kill_after=50_000)
    stored, _ = assert_intact_after_kill(path, run_id)
    assert stored > 0


# Failing storage: full disk, read-only file or folder, a stalled writer.


def timed_appends(recorder, frames, *, pace: float = 0.0) -> tuple[list[bool], float]:
    """Append frames (sleeping `pace` between them); returns the results and the longest call."""
    results, longest = [], 0.0
    for frame in frames:
        start = time.perf_counter()
        results.append(recorder.append(frame))
        longest = max(longest, time.perf_counter() - start)
        if pace:
            time.sleep(pace)
    return results, longest


def wait_for(predicate, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def settled(recorder, appended: int) -> bool:
    """Every appended frame has been written or has failed (none queued or in flight)."""
    status = recorder.status()
    return status.frames_written + status.frames_failed == appended


def test_full_disk_is_reported_and_recording_resumes_when_space_returns(tmp_path):
    store = Store(tmp_path / "console.db", max_size_bytes=192 * 1024)
    filler = store.add_profile("filler", json.dumps({"pad": "x" * 60_000}))
    run_id = store.create_run("Lt. Full", "ror-9g", "{}", CFS, started_by="instructor")
    recorder = store.recorder(run_id, flush_interval_s=0.05)
    frames = [frame_at(i) for i in range(3400)]
    # The first 150 frames fit (about 45 kB are left); the next ones fill the database.
    results, longest = timed_appends(recorder, frames[:150])
    wait_for(lambda: settled(recorder, 150))
    assert recorder.status().frames_written == 150 and recorder.error is None
    more, slowest = timed_appends(recorder, frames[150:3000], pace=0.0002)
    results, longest = results + more, max(longest, slowest)
    wait_for(lambda: settled(recorder, 3000))
    assert "database or disk is full" in recorder.status().last_error
    assert all(results) and longest < 0.05
    written = recorder.status().frames_written
    assert 150 <= written < 3000 and recorder.frames_lost == 3000 - written

    # Reads still work and show what was stored; other writes fail clearly.
    kept = [frames[i] for i in store.run_series(run_id).seq.tolist()]
    assert len(kept) == written
    assert_csv_is_frames("".join(store.telemetry_csv(run_id)), kept, 3)
    assert store.get_run(run_id).summary.frames == written
    with pytest.raises(StoreWriteError, match="database or disk is full"):
        store.add_profile("big", json.dumps({"pad": "y" * 100_000}))

    # Space comes back: the next batches are stored, the loss stays counted.
    store.delete_profile(filler)
    more, longest = timed_appends(recorder, frames[3000:3400], pace=0.0002)
    status = recorder.close()
    assert all(more) and longest < 0.05
    assert status.error is None and "database or disk is full" in status.last_error
    assert status.frames_written == written + 400
    run = store.get_run(run_id)
    assert run.summary.frames == written + 400
    assert run.summary.frames_lost == status.frames_lost == 3000 - written
    tail = store.run_series(run_id, start_s=frames[3000].t)
    assert_series_is_frames(tail, frames[3000:3400])
    store.finish_run(run_id, "completed")
    store.close()


@pytest.mark.parametrize("what", ["file", "folder"])
def test_read_only_database_reads_work_and_writes_fail_clearly(tmp_path, what):
    folder = tmp_path / "db"
    path = folder / "console.db"
    frames = [frame_at(i) for i in range(300)]
    with Store(path) as store:
        done = record(store, frames)
        store.finish_run(done, "completed")
        open_run = store.create_run("Lt. B", "ror-9g", "{}", CFS, started_by="instructor")
        profile = store.add_profile("p", '{"name": "p"}')
    with read_only(path if what == "file" else folder), Store(path) as store:
        assert not store.writable
        assert f"the {what} is not writable" in store.read_only_reason
        assert [r.id for r in store.list_runs()] == [open_run, done]
        assert store.get_profile(profile).name == "p"
        assert_csv_is_frames("".join(store.telemetry_csv(done)), frames, 3)
        with pytest.raises(StoreWriteError, match="read-only"):
            store.add_profile("q", "{}")
        with pytest.raises(StoreWriteError):
            store.mark_interrupted()

        recorder = store.recorder(open_run, flush_interval_s=0.05)
        # One malformed frame among them: each frame is counted as failed exactly once.
        results, longest = timed_appends(recorder, [*frames, object()], pace=0.0005)
        wait_for(lambda: settled(recorder, 301))
        assert recorder.error.startswith("cannot store telemetry")
        status = recorder.close()
        assert all(results) and longest < 0.05
        assert status.frames_failed == 301 and status.frames_written == 0
        assert store.get_run(open_run).outcome is None


def test_a_stalled_writer_never_blocks_append_and_drops_are_counted(tmp_path):
    path = tmp_path / "console.db"
    store = Store(path, busy_timeout_s=10.0)
    run_id = store.create_run("Lt. Stall", "ror-9g", "{}", CFS, started_by="instructor")
    recorder = store.recorder(run_id, capacity=100, flush_interval_s=0.05)
    frames = [frame_at(i) for i in range(600)]
    blocker = sqlite3.connect(path, isolation_level=None)
    blocker.execute("BEGIN IMMEDIATE")  # another writer holds the lock: the writer thread waits
    try:
        results, longest = timed_appends(recorder, frames[:500], pace=0.001)
        assert longest < 0.05
        assert not all(results), "the queue is bounded"
    finally:
        blocker.execute("ROLLBACK")
        blocker.close()
    results += timed_appends(recorder, frames[500:])[0]
    status = recorder.close()
    accepted = [f for f, ok in zip(frames, results, strict=True) if ok]
    assert status.frames_dropped == results.count(False) > 0
    assert status.frames_written == len(accepted) and status.error is None
    assert_series_is_frames(store.run_series(run_id), accepted)
    assert store.get_run(run_id).summary.frames_lost == status.frames_dropped
    store.close()


def test_malformed_frames_are_reported_not_raised(store):
    run_id = store.create_run("Lt. M", "ror-9g", "{}", CFS, started_by="instructor")
    good = [frame_at(i) for i in range(10)]
    four_joints = frame_at(10, n_axes=4)
    not_a_number = replace(good[0], g="nine")
    with store.recorder(run_id, flush_interval_s=0.05) as recorder:
        for frame in [*good[:5], four_joints, not_a_number, object(), *good[5:]]:
            assert recorder.append(frame)
    status = recorder.status()
    assert status.frames_failed == 3 and status.frames_written == 10
    assert "malformed" in status.last_error or "not a number" in status.last_error
    assert_series_is_frames(store.run_series(run_id), good)
