"""Schemathesis against the running console's own OpenAPI description: every operation, with no
token, the observer's and the instructor's, in valid and invalid shapes (over 1,000 requests).

Two properties: the console never answers 5xx, and a refused request (4xx) changes nothing: the
profiles, the run records and their notes, and the machine's state are as they were (the state is
compared when it is one that stays put: idle, estop, fault).

Schemathesis is used through its Hypothesis strategies (`operation.as_strategy`); its pytest plugin
does not run under this pytest version.
"""

from __future__ import annotations

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode

from tests.service_harness import TOKENS, ServerProcess

ROLES = (None, "observer", "instructor")
EXAMPLES_PER_MODE = 14
STABLE = {"idle", "estop", "fault"}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    console = ServerProcess(tmp_path_factory.mktemp("fuzz") / "console.db", time_scale=50.0)
    yield console
    console.stop()


def snapshot(api: httpx.Client) -> tuple:
    """What a refused request must leave as it was."""
    profiles = tuple(sorted((p["id"], p["name"]) for p in api.get("/api/profiles").json()))
    runs = tuple((r["id"], r["trainee"], r["notes"]) for r in api.get("/api/runs").json())
    state = api.get("/api/run").json()["state"]
    return profiles, runs, state


def same(before: tuple, after: tuple) -> bool:
    if before[:2] != after[:2]:
        return False
    return before[2] == after[2] or before[2] not in STABLE


def fuzz(operation, mode: GenerationMode, server, api: httpx.Client, sent: dict[str, int]) -> None:
    name = f"{operation.method.upper()} {operation.path}"

    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(
        max_examples=EXAMPLES_PER_MODE,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    def check(case):
        for role in ROLES:
            headers = {"Authorization": f"Bearer {TOKENS[role]}"} if role else {}
            before = snapshot(api)
            response = case.call(base_url=server.base, headers=headers, timeout=30)
            sent[name] = sent.get(name, 0) + 1
            assert response.status_code < 500, (
                f"{case.method} {case.formatted_path} as {role}: "
                f"{response.status_code} {response.text[:300]}"
            )
            if 400 <= response.status_code < 500:
                after = snapshot(api)
                assert same(before, after), (
                    f"{case.method} {case.formatted_path} as {role} was refused with "
                    f"{response.status_code} but changed {before} -> {after}"
                )

    try:
        check()
    except Unsatisfiable:
        # An operation without parameters or body has no invalid shape to send.
        assert mode is GenerationMode.NEGATIVE, name


def test_no_server_errors_and_refusals_change_nothing(server):
    schema = schemathesis.openapi.from_url(f"{server.base}/openapi.json")
    api = server.client("instructor")
    operations = [result.ok() for result in schema.get_all_operations()]
    sent: dict[str, int] = {}
    for operation in operations:
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            fuzz(operation, mode, server, api, sent)
    assert set(sent) == {f"{o.method.upper()} {o.path}" for o in operations}
    assert sum(sent.values()) >= 1000, sent
