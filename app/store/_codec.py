"""Telemetry frames <-> the compact blob of one stored batch.

A batch is a numpy structured array, one record per frame, every float kept as float64 so an export
repeats the recorded values bit for bit. On disk the record bytes are transposed (all first bytes,
then all second bytes, ...) and deflated: sign, exponent and leading mantissa bytes of neighbouring
samples are nearly equal, so this byte shuffle lets zlib remove about a third of the size
(benchmarks/bench_store.py measures it) at a fraction of the writer's time budget.

`g_cmd` None is stored as NaN; `phase` None (idle) as -1.
"""

from __future__ import annotations

import json
import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from numbers import Integral
from typing import get_args

import numpy as np

from app.telemetry import Frame, RunState
from core.trajectory import PHASES

RUN_STATES: tuple[RunState, ...] = get_args(RunState)
"""State codes: a stored record holds `RUN_STATES.index(state)`."""

NO_PHASE = -1

_PHASE_CODE = {name: code for code, name in enumerate(PHASES)} | {None: NO_PHASE}
_STATE_CODE = {name: code for code, name in enumerate(RUN_STATES)}
_INT64 = 2**63
_INT32 = 2**31
_DEFLATE_LEVEL = 1  # levels 1 and 6 give the same size on telemetry; 1 is faster


@cache
def frame_dtype(n_axes: int) -> np.dtype:
    """Record layout of one frame of a machine with `n_axes` joints (little-endian)."""
    joints = ("<f8", (n_axes,))
    vector = ("<f8", (3,))
    return np.dtype(
        [
            ("seq", "<i8"),
            ("t", "<f8"),
            ("g_cmd", "<f8"),
            ("g", "<f8"),
            ("gx", "<f8"),
            ("gy", "<f8"),
            ("gz", "<f8"),
            ("q", *joints),
            ("dq", *joints),
            ("ddq", *joints),
            ("q_cmd", *joints),
            ("w", *vector),
            ("coupling", *vector),
            ("segment", "<i4"),
            ("phase", "i1"),
            ("state", "i1"),
        ]
    )


@dataclass(frozen=True, eq=False)
class PackedFrames:
    """Frames ready to store: the records, their alarms, and the frames that could not be packed."""

    records: np.ndarray
    alarms: dict[int, tuple[str, ...]]
    """Alarms by position in `records`, only for frames that had some."""
    rejected: list[str]
    """Why each rejected frame could not be stored."""


def pack(frames: Sequence[Frame], n_axes: int) -> PackedFrames:
    """Turn frames into records; a malformed frame is rejected with its reason, never raised."""
    rows = []
    alarms: dict[int, tuple[str, ...]] = {}
    rejected = []
    for frame in frames:
        try:
            problem = _problem(frame, n_axes)
            frame_alarms = tuple(str(a) for a in frame.alarms) if problem is None else ()
        except TypeError as exc:  # e.g. a number where a tuple belongs
            problem = f"malformed ({exc})"
        if problem is not None:
            rejected.append(f"frame seq {getattr(frame, 'seq', None)!r}: {problem}")
            continue
        if frame_alarms:
            alarms[len(rows)] = frame_alarms
        rows.append(
            (
                frame.seq,
                frame.t,
                math.nan if frame.g_cmd is None else frame.g_cmd,
                frame.g,
                frame.gx,
                frame.gy,
                frame.gz,
                frame.q,
                frame.dq,
                frame.ddq,
                frame.q_cmd,
                frame.w,
                frame.coupling,
                frame.segment,
                _PHASE_CODE[frame.phase],
                _STATE_CODE[frame.state],
            )
        )
    dtype = frame_dtype(n_axes)
    try:
        records = np.array(rows, dtype=dtype)
    except (TypeError, ValueError):
        records, alarms = _pack_one_by_one(rows, alarms, dtype, rejected)
    return PackedFrames(records, alarms, rejected)


def _pack_one_by_one(
    rows: list[tuple],
    alarms: dict[int, tuple[str, ...]],
    dtype: np.dtype,
    rejected: list[str],
) -> tuple[np.ndarray, dict[int, tuple[str, ...]]]:
    """The slow path when some field holds something that is not a number: find the bad frames."""
    kept, kept_alarms = [], {}
    for i, row in enumerate(rows):
        try:
            kept.append(np.array([row], dtype=dtype))
        except (TypeError, ValueError) as exc:
            rejected.append(f"frame seq {row[0]!r}: a field is not a number ({exc})")
            continue
        if i in alarms:
            kept_alarms[len(kept) - 1] = alarms[i]
    return (np.concatenate(kept) if kept else np.zeros(0, dtype)), kept_alarms


def _problem(frame: Frame, n_axes: int) -> str | None:
    """What stops a frame from being stored, or None. Checked in the writer, not in append().

    The common case is tested first with cheap comparisons; the reasons are worked out only for
    a frame that fails them (ABC isinstance checks cost more than the rest of packing).
    """
    if not isinstance(frame, Frame):
        return f"not a Frame but {type(frame).__name__}"
    if frame.phase not in _PHASE_CODE:
        return f"phase {frame.phase!r} is not one of {', '.join(PHASES)} or None"
    if frame.state not in _STATE_CODE:
        return f"state {frame.state!r} is not one of {', '.join(RUN_STATES)}"
    if not _integer(frame.seq, _INT64):
        return "seq must be a 64-bit integer"
    if not _integer(frame.segment, _INT32):
        return f"segment {frame.segment!r} must be a 32-bit integer"
    joints = (frame.q, frame.dq, frame.ddq, frame.q_cmd)
    if any(len(j) != n_axes for j in joints):
        counts = ", ".join(f"{len(j)}" for j in joints)
        return f"q, dq, ddq, q_cmd have {counts} joints; the run's machine has {n_axes}"
    if len(frame.w) != 3 or len(frame.coupling) != 3:
        return f"w and coupling need 3 components, not {len(frame.w)} and {len(frame.coupling)}"
    if not math.isfinite(frame.t):
        return f"t = {frame.t!r} is not a finite time"
    return None


def _integer(value: object, bound: int) -> bool:
    """A signed integer that fits in a field of +-bound (numpy integers included)."""
    if type(value) is not int and not isinstance(value, Integral):
        return False
    return -bound <= value < bound


def encode(records: np.ndarray) -> bytes:
    """Byte-shuffled, deflated record bytes."""
    raw = records.view(np.uint8).reshape(len(records), records.dtype.itemsize)
    return zlib.compress(np.ascontiguousarray(raw.T).tobytes(), _DEFLATE_LEVEL)


def decode(blob: bytes, n: int, n_axes: int) -> np.ndarray:
    """The `n` records of a stored batch."""
    dtype = frame_dtype(n_axes)
    shuffled = np.frombuffer(zlib.decompress(blob), np.uint8).reshape(dtype.itemsize, n)
    return np.ascontiguousarray(shuffled.T).view(dtype).reshape(n)


def encode_alarms(alarms: dict[int, tuple[str, ...]]) -> str | None:
    """Sparse alarms as JSON `[[position, [name, ...]], ...]`, None when no frame had any."""
    return json.dumps([[i, list(a)] for i, a in alarms.items()]) if alarms else None


def decode_alarms(text: str | None) -> dict[int, tuple[str, ...]]:
    return {int(i): tuple(a) for i, a in json.loads(text)} if text else {}
