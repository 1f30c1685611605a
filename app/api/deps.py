"""What route functions take: the running console and the caller's role."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from app.auth import Role, authenticated, instructor
from app.console import Console


def get_console(request: Request) -> Console:
    return request.app.state.console


ConsoleDep = Annotated[Console, Depends(get_console)]
AnyRole = Annotated[Role, Depends(authenticated)]
"""Instructor or observer (401 without a valid token)."""
InstructorRole = Annotated[Role, Depends(instructor)]
"""The instructor only (403 for the observer)."""
