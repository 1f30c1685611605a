"""The profile library: list, read, upload, delete, and plan with the pre-flight report."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from fastapi.concurrency import run_in_threadpool

from app.api.deps import AnyRole, ConsoleDep, InstructorRole
from app.api.errors import responses
from app.api.models import PlanResult, ProfileCreated
from app.api.uploads import located_in_csv, parse_upload, read_upload
from app.catalog import ProfileDetail, ProfileEntry
from app.preview import plan_series
from core.errors import InvalidInput
from core.planner import plan
from core.report import preflight

router = APIRouter(prefix="/api/profiles", tags=["profiles"])

UPLOAD_BODY = {
    "required": True,
    "content": {
        "application/json": {"schema": {"$ref": "#/components/schemas/Profile"}},
        "multipart/form-data": {
            "schema": {
                "type": "object",
                "required": ["file"],
                "properties": {
                    "file": {
                        "type": "string",
                        "format": "binary",
                        "description": "a profile JSON file, or a CSV file (t_s,g[,gy][,gx])",
                    },
                    "name": {
                        "type": "string",
                        "description": "the name of a CSV profile (default: the file's stem)",
                    },
                },
            }
        },
    },
}


@router.get("", response_model=list[ProfileEntry], responses=responses(401))
def list_profiles(console: ConsoleDep, _: AnyRole) -> list[ProfileEntry]:
    """Built-in profiles, then uploaded ones (oldest first)."""
    return console.catalog.entries()


@router.get("/{profile_id}", response_model=ProfileDetail, responses=responses(401, 404))
def get_profile(profile_id: str, console: ConsoleDep, _: AnyRole) -> ProfileDetail:
    return console.catalog.get(profile_id)


@router.post(
    "",
    status_code=201,
    response_model=ProfileCreated,
    responses=responses(401, 403, 413, 415, 422, 503),
    openapi_extra={"requestBody": UPLOAD_BODY},
)
async def upload_profile(
    request: Request, response: Response, console: ConsoleDep, _: InstructorRole
) -> ProfileCreated:
    """Store a profile: a JSON body, or a multipart form with a JSON or CSV file in `file`.
    Invalid (also: beyond what this machine can take): 422 with every problem located, nothing
    stored."""
    upload = await read_upload(request, limit=console.config.max_upload_bytes)

    def store() -> ProfileEntry:
        profile, text = parse_upload(upload)
        try:
            return console.catalog.add(profile, kind=upload.kind, text=text)
        except InvalidInput as error:
            if upload.kind != "csv":
                raise
            raise located_in_csv(error, profile) from None

    entry = await run_in_threadpool(store)
    response.headers["Location"] = f"/api/profiles/{entry.id}"
    return ProfileCreated(id=entry.id, summary=entry)


@router.delete("/{profile_id}", status_code=204, responses=responses(401, 403, 404, 409, 503))
def delete_profile(profile_id: str, console: ConsoleDep, _: InstructorRole) -> Response:
    """Delete an uploaded profile (runs keep their own copy). Built-ins: 409."""
    console.catalog.delete(profile_id)
    return Response(status_code=204)


@router.post(
    "/{profile_id}/plan", response_model=PlanResult, responses=responses(401, 403, 404, 422, 503)
)
def plan_profile(profile_id: str, console: ConsoleDep, _: InstructorRole) -> PlanResult:
    """Plan the profile from where the machine is: the pre-flight report (feasible or not, with
    every violation) and a preview series for plots; the 3D view shows the plan to scrub through.
    A profile beyond this machine's bounds: 422 with the issues."""
    profile = console.catalog.profile(profile_id)
    planned = plan(profile, console.machine, start_q=console.runner.position())
    if console.view is not None:
        console.view.preview(planned.trajectory, title=profile.name)
    return PlanResult(report=preflight(planned), preview=plan_series(planned.trajectory))
