"""Who may do what: the instructor and observer tokens, and how requests present them.

Roles (DESIGN.md, "HTTP API"): the instructor token may do everything; the observer token may read,
watch, abort and E-stop. REST requests carry `Authorization: Bearer <token>`; the telemetry
WebSocket takes `?token=<token>` (the contract) or, to keep the token out of URLs and logs, a
subprotocol `token.<token>` next to `TELEMETRY_SUBPROTOCOL`.

Tokens are compared in constant time (`hmac.compare_digest`), so the time a refusal takes says
nothing about how much of a guess was right. They are never logged: `install_log_redaction` scrubs
them, and any `token=` query value, from uvicorn's access and error logs.
"""

from __future__ import annotations

import hmac
import logging
import re
import secrets
from dataclasses import dataclass
from typing import Annotated, Literal

from fastapi import Depends, HTTPException, Request

from core.errors import InvalidInput, Issue

Role = Literal["instructor", "observer"]

TOKEN_PATTERN = re.compile(r"[A-Za-z0-9._~-]{16,256}")
"""Tokens travel in headers, URLs and WebSocket subprotocol names: unreserved URL characters only
(all three accept them unescaped), and long enough not to be guessed."""

TOKEN_SUBPROTOCOL_PREFIX = "token."
TELEMETRY_SUBPROTOCOL = "centrifuge-telemetry"
"""The subprotocol the telemetry WebSocket accepts with, when the client offers it."""


@dataclass(frozen=True)
class Tokens:
    """The two tokens of a console."""

    instructor: str
    observer: str

    def __post_init__(self) -> None:
        issues = []
        for role in ("instructor", "observer"):
            token = getattr(self, role)
            if not isinstance(token, str) or TOKEN_PATTERN.fullmatch(token) is None:
                issues.append(
                    Issue(
                        f"{role}_token",
                        None,  # never echo a token
                        "must be 16 to 256 characters from A-Z a-z 0-9 . _ ~ -",
                    )
                )
        if not issues and hmac.compare_digest(self.instructor, self.observer):
            issues.append(Issue("observer_token", None, "must differ from the instructor token"))
        if issues:
            raise InvalidInput("tokens", issues)

    @classmethod
    def generate(cls) -> Tokens:
        return cls(secrets.token_urlsafe(24), secrets.token_urlsafe(24))

    def role_of(self, token: str | None) -> Role | None:
        """The role of a presented token, None for anything else (constant time per token)."""
        if not token:
            return None
        presented = token.encode("utf-8", "replace")
        role: Role | None = None
        # Both comparisons always run: which token matched does not show in the timing either.
        if hmac.compare_digest(presented, self.instructor.encode()):
            role = "instructor"
        if hmac.compare_digest(presented, self.observer.encode()):
            role = "observer"
        return role

    def values(self) -> tuple[str, str]:
        return self.instructor, self.observer


def bearer_token(request: Request) -> str | None:
    scheme, _, credentials = request.headers.get("authorization", "").partition(" ")
    if scheme.lower() != "bearer" or not credentials.strip():
        return None
    return credentials.strip()


def websocket_token(query_token: str | None, offered: list[str]) -> str | None:
    """The token of a WebSocket handshake: the `token` query parameter, else a subprotocol
    `token.<value>`."""
    if query_token:
        return query_token
    for name in offered:
        if name.startswith(TOKEN_SUBPROTOCOL_PREFIX):
            return name.removeprefix(TOKEN_SUBPROTOCOL_PREFIX)
    return None


def chosen_subprotocol(offered: list[str]) -> str | None:
    """The subprotocol to accept with. A browser that offered any drops a handshake that names
    none, so one is always chosen then; the telemetry name first, so the token is not echoed."""
    if TELEMETRY_SUBPROTOCOL in offered:
        return TELEMETRY_SUBPROTOCOL
    return offered[0] if offered else None


def _tokens(request: Request) -> Tokens:
    return request.app.state.tokens


def authenticated(request: Request) -> Role:
    """FastAPI dependency: the caller's role; 401 without a valid bearer token."""
    token = bearer_token(request)
    if token is None:
        raise HTTPException(
            401,
            "this needs a token: Authorization: Bearer <token>",
            headers={"WWW-Authenticate": "Bearer"},
        )
    role = _tokens(request).role_of(token)
    if role is None:
        raise HTTPException(
            401,
            "the token is not valid",
            headers={"WWW-Authenticate": 'Bearer error="invalid_token"'},
        )
    return role


def instructor(role: Annotated[Role, Depends(authenticated)]) -> Role:
    """FastAPI dependency: the instructor only; 403 for the observer."""
    if role != "instructor":
        raise HTTPException(
            403, "only the instructor may do this; the observer may read, watch, abort and E-stop"
        )
    return role


_TOKEN_QUERY = re.compile(r"(token=)[^&\s\"']+", re.IGNORECASE)
REDACTED = "[redacted]"


class TokenRedaction(logging.Filter):
    """Removes the tokens, and any `token=` query value, from a log record's message and args."""

    def __init__(self, tokens: Tokens) -> None:
        super().__init__("centrifuge-token-redaction")
        self._secrets = tokens.values()

    def redact(self, text: str) -> str:
        for secret in self._secrets:
            text = text.replace(secret, REDACTED)
        return _TOKEN_QUERY.sub(rf"\g<1>{REDACTED}", text)

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = self.redact(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(self.redact(a) if isinstance(a, str) else a for a in record.args)
        return True


REDACTED_LOGGERS = ("uvicorn", "uvicorn.error", "uvicorn.access", "fastapi")


def install_log_redaction(tokens: Tokens) -> None:
    """Put a TokenRedaction on uvicorn's loggers (a filter on a logger sees only records logged
    there, so each one gets it). Call after uvicorn configured logging; replaces an earlier one."""
    for name in REDACTED_LOGGERS:
        logger = logging.getLogger(name)
        for old in [f for f in logger.filters if isinstance(f, TokenRedaction)]:
            logger.removeFilter(old)
        logger.addFilter(TokenRedaction(tokens))
