"""The profiles a console offers: the built-in library (`core.library`) and the uploaded ones
(`app.store`), under one set of ids (built-in: the library file stem; uploaded: "u-<n>")."""

from __future__ import annotations

import threading
from typing import Literal

from pydantic import BaseModel, ConfigDict

from app.store import ProfileKind, Store, StoredProfile, UnknownProfile, is_uploaded_profile_id
from core.errors import InvalidInput
from core.library import ProfileSummary, builtin, builtin_summaries, summarize
from core.machine import Machine
from core.profile import Profile, check_against, parse_profile_json


class ProfileEntry(ProfileSummary):
    """A profile as the list shows it (duration_s with the return to baseline; peak_g in G)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    builtin: bool
    kind: Literal["builtin"] | ProfileKind
    """"builtin", or how it was uploaded: "json" or "csv"."""
    created_at: str | None
    """Upload time (ISO 8601 UTC); None for built-ins."""


class ProfileDetail(BaseModel):
    model_config = ConfigDict(frozen=True)

    summary: ProfileEntry
    profile: Profile
    uploaded_text: str | None
    """The uploaded file as it was (JSON or CSV text); None for built-ins."""


class ProfileIsBuiltin(ValueError):
    """A built-in profile cannot be changed or deleted."""

    def __init__(self, profile_id: str) -> None:
        super().__init__(f"{profile_id!r} is a built-in profile; built-ins cannot be deleted")


class Catalog:
    """Built-in and uploaded profiles for one machine. Thread-safe."""

    def __init__(self, store: Store, machine: Machine) -> None:
        self._store = store
        self._machine = machine
        self._builtins = {
            s.id: ProfileEntry(**s.model_dump(), builtin=True, kind="builtin", created_at=None)
            for s in builtin_summaries()
        }
        self._lock = threading.Lock()
        self._uploaded: dict[str, tuple[Profile, ProfileEntry]] = {}
        """Parsed uploaded profiles by id (they never change; deleted ones are dropped)."""

    def entries(self) -> list[ProfileEntry]:
        """Built-ins (by id), then uploaded profiles (oldest first)."""
        uploaded = [self._uploaded_profile(p.id, p)[1] for p in self._store.list_profiles()]
        return [*self._builtins.values(), *uploaded]

    def get(self, profile_id: str) -> ProfileDetail:
        profile, entry = self._lookup(profile_id)
        text = None if entry.builtin else self._store.get_profile(profile_id).source
        return ProfileDetail(summary=entry, profile=profile, uploaded_text=text)

    def profile(self, profile_id: str) -> Profile:
        """The profile with this id; UnknownProfile if there is none."""
        return self._lookup(profile_id)[0]

    def add(self, profile: Profile, *, kind: ProfileKind, text: str) -> ProfileEntry:
        """Store an uploaded profile that this machine can take; InvalidInput (every issue)
        otherwise, and nothing is stored."""
        issues = check_against(profile, self._machine)
        if issues:
            raise InvalidInput(f"profile {profile.name!r} on {self._machine.name}", issues)
        profile_id = self._store.add_profile(
            profile.name, profile.to_json(), kind=kind, source=text
        )
        return self._uploaded_profile(profile_id, None)[1]

    def delete(self, profile_id: str) -> None:
        if profile_id in self._builtins:
            raise ProfileIsBuiltin(profile_id)
        self._store.delete_profile(profile_id)
        with self._lock:
            self._uploaded.pop(profile_id, None)

    def _lookup(self, profile_id: str) -> tuple[Profile, ProfileEntry]:
        if profile_id in self._builtins:
            return builtin(profile_id), self._builtins[profile_id]
        if not is_uploaded_profile_id(profile_id):
            raise UnknownProfile(profile_id)
        return self._uploaded_profile(profile_id, None)

    def _uploaded_profile(
        self, profile_id: str, stored: StoredProfile | None
    ) -> tuple[Profile, ProfileEntry]:
        """An uploaded profile, parsed once (`stored` if the caller has read it already)."""
        with self._lock:
            known = self._uploaded.get(profile_id)
        if known is not None:
            return known
        stored = stored or self._store.get_profile(profile_id)
        profile = parse_profile_json(stored.profile_json, source=f"stored profile {profile_id}")
        summary = summarize(profile, profile_id=profile_id)
        entry = ProfileEntry(
            **summary.model_dump(), builtin=False, kind=stored.kind, created_at=stored.created_at
        )
        with self._lock:
            self._uploaded[profile_id] = (profile, entry)
        return profile, entry
