"""Run records: list, detail, telemetry CSV, plot series, notes, replay in the 3D view."""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Query
from fastapi.responses import StreamingResponse

from app.api.deps import AnyRole, ConsoleDep, InstructorRole
from app.api.errors import responses
from app.api.models import NotesRequest, Replaying, RunDetail
from app.preview import MAX_POINTS, Series, recorded_series
from app.store import RunInfo
from core.machine import machine_from_dict

router = APIRouter(prefix="/api/runs", tags=["run records"])

RunId = Annotated[int, Path(ge=1, le=2**63 - 1, description="a run's id (SQLite integer)")]
"""Bounded like the database's integers: a larger id is a 422, not an overflow deep in the store."""

REPLAY_POINTS = 20_000
"""Samples a replay loads into the 3D view (every 5 ms up to ~100 s runs, evenly fewer beyond)."""


@router.get("", response_model=list[RunInfo], responses=responses(401, 422))
def list_runs(
    console: ConsoleDep,
    _: AnyRole,
    limit: Annotated[int, Query(ge=1, le=10_000)] = 100,
    offset: Annotated[int, Query(ge=0, le=2**63 - 1)] = 0,
    trainee: str | None = None,
) -> list[RunInfo]:
    """Runs newest first with their outcome and summary figures; `trainee` filters by name."""
    return console.store.list_runs(limit=limit, offset=offset, trainee=trainee)


@router.get("/{run_id}", response_model=RunDetail, responses=responses(401, 404))
def get_run(run_id: RunId, console: ConsoleDep, _: AnyRole) -> RunDetail:
    """One run: outcome, who stopped it and why, figures, notes, the profile and machine as they
    were, and the alarms over the run."""
    record = console.store.get_run(run_id)
    info = RunInfo(**{f: getattr(record, f) for f in RunInfo.__dataclass_fields__})
    return RunDetail(
        run=info,
        profile=json.loads(record.profile_json),
        machine=json.loads(record.machine_json),
        alarms=console.store.run_alarms(run_id),
    )


@router.get(
    "/{run_id}/telemetry.csv",
    response_class=StreamingResponse,
    responses={
        200: {"content": {"text/csv": {}}, "description": "the trajectory CSV of DESIGN.md"},
        **responses(401, 404),
    },
)
def telemetry_csv(
    run_id: RunId, console: ConsoleDep, _: AnyRole, commanded: bool = False
) -> StreamingResponse:
    """Every stored frame as the trajectory CSV (t, phase, segment, g_cmd, g, gx, gy, gz,
    q1..qN, dq1..dqN, ddq1..ddqN, wx, wy, wz; `commanded` adds q1_cmd..qN_cmd), streamed."""
    chunks = console.store.telemetry_csv(run_id, commanded=commanded)
    return StreamingResponse(
        chunks,
        media_type="text/csv; charset=utf-8",
        headers={"Content-Disposition": f'attachment; filename="run-{run_id}.csv"'},
    )


@router.get("/{run_id}/series", response_model=Series, responses=responses(401, 404, 422))
def run_series(
    run_id: RunId,
    console: ConsoleDep,
    _: AnyRole,
    max_points: Annotated[int, Query(ge=10, le=20_000)] = MAX_POINTS,
) -> Series:
    """The recorded run for plots (highest |G| of each group of samples kept)."""
    machine = machine_from_dict(json.loads(console.store.get_run(run_id).machine_json))
    series = console.store.run_series(run_id, max_points=max_points, pick="peak")
    return recorded_series(series, machine)


@router.put("/{run_id}/notes", status_code=204, responses=responses(401, 403, 404, 422, 503))
def set_notes(run_id: RunId, body: NotesRequest, console: ConsoleDep, _: InstructorRole) -> None:
    """Replace the instructor's notes on a run (also after it ended)."""
    console.store.set_notes(run_id, body.notes)


@router.post("/{run_id}/replay", response_model=Replaying, responses=responses(401, 403, 404, 409))
def replay(run_id: RunId, console: ConsoleDep, _: InstructorRole) -> Replaying:
    """Load a recorded run into the 3D view to scrub through (shown while the machine is idle)."""
    view = console.view
    if view is None:
        raise HTTPException(409, "this console runs without the 3D view")
    record = console.store.get_run(run_id)
    if record.machine_name != console.machine.name:
        raise HTTPException(409, f"run {run_id} was on {record.machine_name}, not this machine")
    series = console.store.run_series(run_id, max_points=REPLAY_POINTS, pick="every")
    if len(series) < 2:
        raise HTTPException(409, f"run {run_id} has too little telemetry to replay")
    view.replay(series.t, series.q, series.felt, series.phase, title=f"run {run_id}")
    return Replaying(run_id=run_id, samples=len(series))
