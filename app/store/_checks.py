"""Checks of the values people and callers hand the store; each problem becomes a located Issue."""

from __future__ import annotations

import json
from datetime import datetime

from core.errors import Issue

from ._records import utc_now, utc_text

MAX_NAME_CHARS = 200
MAX_NOTES_CHARS = 20_000
MAX_REASON_CHARS = 2_000
MAX_PROFILE_CHARS = 1_000_000


def text_issues(field: str, value: object, *, max_chars: int) -> list[Issue]:
    """Text of at most `max_chars` characters."""
    if not isinstance(value, str):
        return [Issue(field, None, f"must be text, not {type(value).__name__}")]
    if len(value) > max_chars:
        return [Issue(field, len(value), f"is too long: at most {max_chars} characters")]
    return []


def name_issues(field: str, value: object) -> list[Issue]:
    """A short, non-blank text (a name, an id, a role)."""
    issues = text_issues(field, value, max_chars=MAX_NAME_CHARS)
    if not issues and not str(value).strip():
        issues.append(Issue(field, value, "must not be empty"))
    return issues


def json_object_issues(field: str, value: object) -> list[Issue]:
    """JSON text of an object (a profile snapshot)."""
    issues = text_issues(field, value, max_chars=MAX_PROFILE_CHARS)
    if issues:
        return issues
    try:
        decoded = json.loads(str(value))
    except ValueError as exc:
        return [Issue(field, None, f"is not valid JSON: {exc}")]
    if not isinstance(decoded, dict):
        return [Issue(field, None, "must be a JSON object")]
    return []


def moment(field: str, value: str | datetime | None, issues: list[Issue]) -> str:
    """A wall-clock time in the stored form (now when None); appends an issue when unusable."""
    if value is None:
        return utc_now()
    when = value
    if isinstance(value, str):
        try:
            when = datetime.fromisoformat(value)
        except ValueError:
            when = None
    if not isinstance(when, datetime):
        issues.append(Issue(field, value, "must be an ISO 8601 time, e.g. 2026-05-09T07:35:25Z"))
        return ""
    if when.utcoffset() is None:
        issues.append(Issue(field, value, "needs a UTC offset (end it with Z or +00:00)"))
        return ""
    return utc_text(when)
