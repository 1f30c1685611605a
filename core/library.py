"""The built-in profile library (data files in `core/profiles/`, id = file stem) and loading.

`load_profile` is the one way to turn what a person typed (a built-in id or a file path) into a
validated `Profile`.
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from pathlib import Path

from pydantic import BaseModel, ConfigDict

from core.errors import InvalidInput, Issue
from core.machine import MachineKind, load_machine
from core.profile import Profile, parse_profile_csv, parse_profile_json, piecewise


class ProfileSummary(BaseModel):
    """What a list of profiles shows. duration_s includes the return to baseline; peak_g in G."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    id: str
    name: str
    machine: MachineKind | None
    description: str
    source: str | None
    duration_s: float
    peak_g: float


def builtin_ids() -> list[str]:
    """Ids of the built-in profiles, sorted."""
    return list(_ids())


@cache
def _ids() -> tuple[str, ...]:
    files = resources.files("core.profiles").iterdir()
    return tuple(sorted(f.name.removesuffix(".json") for f in files if f.name.endswith(".json")))


def builtin(profile_id: str) -> Profile:
    """A built-in profile by id; InvalidInput naming the known ids for an unknown one."""
    if profile_id not in _ids():
        raise InvalidInput(
            f"profile {profile_id!r}",
            [
                Issue(
                    "id",
                    profile_id,
                    f"not a built-in profile; the built-ins are {', '.join(builtin_ids())}",
                )
            ],
        )
    return _load_builtin(profile_id)


@cache
def _load_builtin(profile_id: str) -> Profile:
    data = resources.files("core.profiles").joinpath(f"{profile_id}.json").read_bytes()
    return parse_profile_json(data, source=f"built-in profile {profile_id}")


def summarize(profile: Profile, *, profile_id: str) -> ProfileSummary:
    """Summary of a profile; the return ramp, if any, at its machine's default offset rate."""
    machine = load_machine(profile.machine or "cfs")
    pw = piecewise(profile, return_rate_g_s=machine.default_offset_rate_g_s)
    return ProfileSummary(
        id=profile_id,
        name=profile.name,
        machine=profile.machine,
        description=profile.description,
        source=profile.source,
        duration_s=pw.duration,
        peak_g=pw.peak_g,
    )


def builtin_summaries() -> list[ProfileSummary]:
    return [summarize(builtin(i), profile_id=i) for i in builtin_ids()]


def load_profile(spec: str | Path) -> Profile:
    """A built-in id, or the path of a profile file (.json, or .csv named after its stem)."""
    if isinstance(spec, str) and spec in _ids():
        return builtin(spec)
    path = Path(spec)
    source = str(path)
    kind = path.suffix.lower()
    if kind not in (".json", ".csv"):
        raise InvalidInput(
            source,
            [
                Issue(
                    "(file)",
                    source,
                    "neither a built-in profile nor a .json or .csv file; the built-ins are "
                    f"{', '.join(builtin_ids())}",
                )
            ],
        )
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InvalidInput(
            source, [Issue("(file)", source, f"cannot be read: {exc.strerror}")]
        ) from None
    if kind == ".json":
        return parse_profile_json(data, source=source)
    return parse_profile_csv(data, name=path.stem, source=source)
