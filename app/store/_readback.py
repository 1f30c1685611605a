"""Stored telemetry batches read back: the CSV export, arrays for replay and plots, alarms.

Every function takes the batches as an iterator of (first frame position, records, alarms JSON)
in frame order, so it holds only a chunk of a long run in memory at a time.
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Iterator

import numpy as np

from core.machine import Machine
from core.trajectory import PHASES, write_csv

from . import _codec
from ._records import AlarmChange, RunSeries, SeriesPick

Batch = tuple[int, np.ndarray, str | None]

_PHASE_TEXT = np.array([*PHASES, ""])
"""CSV phase by code; code -1 (idle) indexes the last entry, an empty cell."""


def csv_chunks(
    batches: Iterable[Batch], machine: Machine, *, commanded: bool, chunk_frames: int
) -> Iterator[str]:
    """The trajectory CSV in pieces of at least `chunk_frames` rows (the header in the first)."""
    parts: list[np.ndarray] = []
    pending = 0
    header = True
    for _, records, _ in batches:
        parts.append(records)
        pending += len(records)
        if pending >= chunk_frames:
            yield _csv_text(machine, np.concatenate(parts), commanded=commanded, header=header)
            parts, pending, header = [], 0, False
    if parts or header:
        empty = np.zeros(0, _codec.frame_dtype(machine.n_axes))
        records = np.concatenate(parts) if parts else empty
        yield _csv_text(machine, records, commanded=commanded, header=header)


def series(
    batches: Iterable[Batch],
    n_axes: int,
    *,
    stride: int,
    pick: SeriesPick,
    window: tuple[float, float],
) -> RunSeries:
    """One sample per group of `stride` consecutive frames with run time inside `window`."""
    lo, hi = window
    picked: list[np.ndarray] = []
    positions: list[np.ndarray] = []
    carry = np.zeros(0, _codec.frame_dtype(n_axes))
    carry_at = np.zeros(0, np.int64)
    for first, records, _ in batches:
        at = first + np.arange(len(records), dtype=np.int64)
        inside = (records["t"] >= lo) & (records["t"] <= hi)
        if not inside.all():
            records, at = records[inside], at[inside]
        # A group may span batches: whole groups are decided, the rest waits for the next batch.
        carry, carry_at = np.concatenate([carry, records]), np.concatenate([carry_at, at])
        whole = len(carry) // stride * stride
        if whole:
            chosen = _choose(carry[:whole], stride, pick)
            picked.append(carry[chosen])
            positions.append(carry_at[chosen])
            carry, carry_at = carry[whole:], carry_at[whole:]
    if len(carry):
        chosen = _choose(carry, len(carry), pick)
        picked.append(carry[chosen])
        positions.append(carry_at[chosen])
    records = np.concatenate(picked) if picked else carry
    return _series(records, np.concatenate(positions) if positions else carry_at, stride)


def alarm_changes(batches: Iterable[Batch]) -> list[AlarmChange]:
    """Every change of the set of active alarms, in frame order."""
    changes: list[AlarmChange] = []
    current: tuple[str, ...] = ()
    for first, records, alarms_text in batches:
        if alarms_text is None and not current:
            continue
        alarms = _codec.decode_alarms(alarms_text)
        for i, t in enumerate(records["t"].tolist()):
            active = alarms.get(i, ())
            if active != current:
                changes.append(AlarmChange(first + i, t, active))
                current = active
    return changes


def _csv_text(machine: Machine, records: np.ndarray, *, commanded: bool, header: bool) -> str:
    out = io.StringIO()
    write_csv(
        out,
        machine,
        t=records["t"],
        phase=_PHASE_TEXT[records["phase"]],
        segment=records["segment"],
        g_cmd=records["g_cmd"],
        q=records["q"],
        dq=records["dq"],
        ddq=records["ddq"],
        q_cmd=records["q_cmd"] if commanded else None,
        felt=np.column_stack([records["gx"], records["gy"], records["gz"]]),
        omega=records["w"],
        g=records["g"],
    )
    text = out.getvalue()
    # write_csv always starts with the header; later chunks continue the same table.
    return text if header else text.partition("\n")[2]


def _choose(records: np.ndarray, stride: int, pick: SeriesPick) -> np.ndarray:
    """Index of the kept frame of each group of `stride` consecutive records."""
    groups = len(records) // stride
    starts = np.arange(groups) * stride
    if pick == "every":
        return starts
    g = records["g"][: groups * stride].reshape(groups, stride)
    return starts + np.where(np.isfinite(g), g, -np.inf).argmax(axis=1)


def _series(records: np.ndarray, positions: np.ndarray, stride: int) -> RunSeries:
    def column(name: str) -> np.ndarray:
        return np.ascontiguousarray(records[name])

    return RunSeries(
        frame=positions,
        seq=column("seq"),
        t=column("t"),
        state=column("state"),
        phase=column("phase"),
        segment=column("segment"),
        g_cmd=column("g_cmd"),
        g=column("g"),
        felt=np.column_stack([records["gx"], records["gy"], records["gz"]]),
        q=column("q"),
        dq=column("dq"),
        ddq=column("ddq"),
        q_cmd=column("q_cmd"),
        w=column("w"),
        coupling=column("coupling"),
        stride=stride,
    )
