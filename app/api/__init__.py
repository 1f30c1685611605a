"""The REST API of the console (DESIGN.md, "HTTP API"): one router per area, the error answers.

Areas: `system` (health, machine, session), `profiles` (library, upload, plan), `control` (run
state and commands, G-stop, heartbeat), `records` (stored runs). Bodies are in `models`.
"""

from fastapi import APIRouter

from app.api import control, profiles, records, system
from app.api.errors import install_error_handlers

router = APIRouter()
for area in (system, profiles, control, records):
    router.include_router(area.router)

__all__ = ["install_error_handlers", "router"]
