"""Reading a profile upload: a JSON body, or a multipart form with the file in the field `file`
(JSON or CSV, told apart by the file name, its content type, or else its first character).

The body is read up to the limit and no further (413 beyond it, also before reading when the
Content-Length says so). `read_upload` only reads (in the event loop); `parse_upload` validates
(a large table takes a while: call it in a worker thread).
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import PurePath

from fastapi import Request
from starlette.datastructures import UploadFile
from starlette.formparsers import MultiPartException, MultiPartParser

from app.api.errors import UnsupportedUpload, UploadTooLarge
from app.store import ProfileKind
from core.errors import InvalidInput, Issue
from core.profile import Profile, Table, _csv_field, parse_profile_csv, parse_profile_json

DEFAULT_CSV_NAME = "uploaded profile"


@dataclass(frozen=True)
class Upload:
    """An uploaded profile file, not yet parsed."""

    kind: ProfileKind
    data: bytes
    source: str
    """How errors name it: "request body" or "uploaded file 'x.csv'"."""
    name: str
    """The name of a CSV profile (a JSON profile names itself)."""


async def read_limited(request: Request, limit: int) -> bytes:
    """The whole request body; UploadTooLarge past `limit` bytes."""
    declared = request.headers.get("content-length", "")
    too_large = f"the upload is larger than the limit of {limit} bytes"
    if declared.isdigit() and int(declared) > limit:
        raise UploadTooLarge(f"{too_large} (Content-Length {declared})")
    body = bytearray()
    async for chunk in request.stream():
        body += chunk
        if len(body) > limit:
            raise UploadTooLarge(too_large)
    return bytes(body)


async def read_upload(request: Request, *, limit: int) -> Upload:
    """The uploaded file; UploadTooLarge, UnsupportedUpload, InvalidInput for a bad form."""
    media = request.headers.get("content-type", "").partition(";")[0].strip().lower()
    if media not in ("application/json", "multipart/form-data"):
        raise UnsupportedUpload(
            f"a profile comes as application/json or as multipart/form-data with the file in "
            f"the field 'file', not {media or 'a body without a Content-Type'}"
        )
    body = await read_limited(request, limit)
    if media == "application/json":
        return Upload(kind="json", data=body, source="request body", name="")
    return await _from_form(request, body)


def parse_upload(upload: Upload) -> tuple[Profile, str]:
    """The validated profile and the uploaded text; InvalidInput lists every located problem."""
    if upload.kind == "csv":
        profile = parse_profile_csv(upload.data, name=upload.name, source=upload.source)
    else:
        profile = parse_profile_json(upload.data, source=upload.source)
    return profile, upload.data.decode("utf-8-sig")  # UTF-8: the parser accepted it


def located_in_csv(error: InvalidInput, profile: Profile) -> InvalidInput:
    """The machine's objections to a parsed CSV profile (which name its fields as a JSON profile
    would, `segments[0].g[k]`) located at the lines of the file: a CSV that parsed has no blank
    or broken line, so table row k is line k + 2."""
    table = profile.segments[0]
    assert isinstance(table, Table), "a CSV profile is one table"
    lines = list(range(2, len(table.t_s) + 2))
    issues = [Issue(_csv_field(i.field, lines), i.value, i.rule) for i in error.issues]
    return InvalidInput(error.source, issues)


async def _from_form(request: Request, body: bytes) -> Upload:
    async def stream() -> AsyncIterator[bytes]:
        yield body

    try:
        form = await MultiPartParser(request.headers, stream(), max_files=1, max_fields=4).parse()
    except MultiPartException as exc:
        raise InvalidInput("upload", [Issue("(multipart)", None, exc.message)]) from None
    try:
        upload = form.get("file")
        if not isinstance(upload, UploadFile):
            issue = Issue("file", None, "the multipart form needs the profile file in 'file'")
            raise InvalidInput("upload", [issue])
        data = await upload.read()
        filename = upload.filename or ""
        source = f"uploaded file {filename!r}" if filename else "uploaded file"
        named = form.get("name")
        name = named if isinstance(named, str) and named.strip() else _stem(filename)
        kind: ProfileKind = "csv" if _is_csv(filename, upload.content_type, data) else "json"
        return Upload(kind=kind, data=data, source=source, name=name)
    finally:
        await form.close()


def _is_csv(filename: str, content_type: str | None, data: bytes) -> bool:
    suffix = PurePath(filename).suffix.lower()
    if suffix in (".csv", ".json"):
        return suffix == ".csv"
    kind = (content_type or "").partition(";")[0].strip().lower()
    if kind in ("text/csv", "application/json"):
        return kind == "text/csv"
    return not data.lstrip(b"\xef\xbb\xbf \t\r\n").startswith(b"{")


def _stem(filename: str) -> str:
    return PurePath(filename).stem or DEFAULT_CSV_NAME
