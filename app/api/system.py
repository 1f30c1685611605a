"""Health, the machine, and who the caller is."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from app.api.deps import AnyRole, ConsoleDep
from app.api.errors import responses
from app.api.models import Health, Session
from core.machine import Machine

router = APIRouter(prefix="/api", tags=["system"])


@router.get(
    "/health",
    response_model=Health,
    responses={503: {"model": Health, "description": "the real-time loop is not running"}},
)
def health(console: ConsoleDep) -> JSONResponse:
    """No token needed. 200 while the real-time loop runs, else 503."""
    body = Health(
        ok=console.loop.running,
        state=console.runner.state,
        store_writable=console.store.writable,
        view_running=console.view is not None,
        loop=console.loop.timing(),
    )
    return JSONResponse(body.model_dump(mode="json"), status_code=200 if body.ok else 503)


@router.get("/machine", response_model=Machine, responses=responses(401))
def machine(console: ConsoleDep, _: AnyRole) -> Machine:
    """The machine JSON of DESIGN.md (`centrifuge machine --json`)."""
    return console.machine


@router.get("/session", response_model=Session, responses=responses(401))
def session(role: AnyRole) -> Session:
    """The role of the presented token."""
    return Session(role=role)
