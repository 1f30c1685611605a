"""Error answers of the REST API: one body shape, and the mapping from the console's exceptions.

Every error body is `{"detail": str, "issues": [...], "violations": [...]}`: `issues` locate bad
input (field, value, rule), `violations` say why a plan cannot be flown (segment, time, quantity,
value, limit). Both are empty where they do not apply.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict

from app.catalog import ProfileIsBuiltin
from app.console import ConsoleUnavailable, StartRefused
from app.motion import MotionUnavailable
from app.runner import RunRefused
from app.store import RunAlreadyEnded, StoreError, UnknownProfile, UnknownRun
from core.errors import InvalidInput, Issue
from core.report import ViolationReport

log = logging.getLogger(__name__)


class IssueOut(BaseModel):
    """One located problem: where, the value found (null if not shown), the rule it breaks."""

    model_config = ConfigDict(frozen=True)

    field: str
    value: Any = None
    rule: str


class ErrorBody(BaseModel):
    model_config = ConfigDict(frozen=True)

    detail: str
    issues: list[IssueOut] = []
    violations: list[ViolationReport] = []


class UploadTooLarge(ValueError):
    """A request body over the upload limit (413)."""


class UnsupportedUpload(ValueError):
    """A profile upload that is neither JSON nor a multipart form (415)."""


def error(
    status: int,
    detail: str,
    *,
    issues: Sequence[Issue] = (),
    violations: Sequence[ViolationReport] = (),
    headers: dict[str, str] | None = None,
) -> JSONResponse:
    body = ErrorBody(
        detail=detail,
        issues=[IssueOut(**jsonable_encoder(i.to_dict())) for i in issues],
        violations=list(violations),
    )
    return JSONResponse(body.model_dump(mode="json"), status_code=status, headers=headers)


def responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI descriptions of the error answers a route can give."""
    meaning = {
        401: "no token, or not a valid one",
        403: "the observer token may not do this",
        404: "no such profile or run",
        409: "refused in the present state (the detail says why)",
        413: "the upload is larger than the limit",
        415: "the upload is neither JSON nor a multipart form",
        422: "invalid input: every problem located in `issues`",
        503: "the console cannot do this now (storage or real-time loop)",
    }
    return {code: {"model": ErrorBody, "description": meaning[code]} for code in codes}


def _validation_issues(exc: RequestValidationError) -> list[Issue]:
    issues = []
    for e in exc.errors():
        loc = [str(part) for part in e.get("loc", ())]
        where = ".".join(loc[1:] if loc and loc[0] in ("body", "query", "path", "header") else loc)
        issues.append(Issue(where or "(body)", e.get("input"), e.get("msg", "invalid")))
    return issues


def install_error_handlers(app: FastAPI) -> None:
    async def invalid_input(_: Request, exc: InvalidInput) -> JSONResponse:
        return error(422, f"{exc.source} is invalid", issues=exc.issues)

    async def invalid_request(_: Request, exc: RequestValidationError) -> JSONResponse:
        return error(422, "the request is invalid", issues=_validation_issues(exc))

    async def not_found(_: Request, exc: KeyError) -> JSONResponse:
        return error(404, str(exc))

    async def conflict(_: Request, exc: Exception) -> JSONResponse:
        if isinstance(exc, StartRefused):
            return error(409, str(exc), issues=exc.issues, violations=exc.violations)
        return error(409, str(exc))

    async def unavailable(_: Request, exc: Exception) -> JSONResponse:
        log.warning("503: %s", exc)
        return error(503, str(exc))

    async def too_large(_: Request, exc: UploadTooLarge) -> JSONResponse:
        return error(413, str(exc))

    async def unsupported(_: Request, exc: UnsupportedUpload) -> JSONResponse:
        return error(415, str(exc))

    app.add_exception_handler(InvalidInput, invalid_input)
    app.add_exception_handler(RequestValidationError, invalid_request)
    for kind in (UnknownProfile, UnknownRun):
        app.add_exception_handler(kind, not_found)
    for kind in (RunRefused, RunAlreadyEnded, ProfileIsBuiltin):
        app.add_exception_handler(kind, conflict)
    for kind in (StoreError, ConsoleUnavailable, MotionUnavailable):
        app.add_exception_handler(kind, unavailable)
    app.add_exception_handler(UploadTooLarge, too_large)
    app.add_exception_handler(UnsupportedUpload, unsupported)
