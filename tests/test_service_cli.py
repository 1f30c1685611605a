"""`centrifuge serve` as a user and the Dockerfile meet it: refusals, generated tokens, and the
image's install and start steps replayed in a fresh virtual environment."""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import httpx
import pytest

from app.cli import is_loopback
from tests.service_harness import INSTRUCTOR, OBSERVER, REPO, ServerProcess

DOCKERFILE = REPO / "Dockerfile"
NOBODY = 65534


def serve(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if not k.startswith("CENTRIFUGE_")}
    return subprocess.run(
        [sys.executable, "-m", "app", "serve", *args],
        cwd=REPO,
        env={**base, **(env or {})},
        capture_output=True,
        text=True,
        timeout=60,
    )


@pytest.mark.parametrize(
    ("host", "loopback"),
    [
        ("127.0.0.1", True),
        ("127.0.0.2", True),
        ("::1", True),
        ("localhost", True),
        ("0.0.0.0", False),
        ("::", False),
        ("10.1.2.3", False),
        ("console.example", False),
    ],
)
def test_loopback_hosts(host, loopback):
    assert is_loopback(host) is loopback


def test_a_reachable_address_needs_both_tokens(tmp_path):
    done = serve("--host", "0.0.0.0", "--db", str(tmp_path / "x.db"))
    assert done.returncode == 2
    assert "--instructor-token (or $CENTRIFUGE_INSTRUCTOR_TOKEN)" in done.stderr
    assert "--observer-token (or $CENTRIFUGE_OBSERVER_TOKEN)" in done.stderr
    done = serve(
        "--host", "0.0.0.0", "--db", str(tmp_path / "x.db"),
        env={"CENTRIFUGE_INSTRUCTOR_TOKEN": INSTRUCTOR},
    )  # fmt: skip
    assert done.returncode == 2 and "--observer-token" in done.stderr
    assert "--instructor-token" not in done.stderr
    assert not (tmp_path / "x.db").exists()


def test_weak_or_equal_tokens_are_refused_without_echoing_them(tmp_path):
    done = serve("--instructor-token", "tiny-tok", "--db", str(tmp_path / "x.db"))
    assert done.returncode == 2
    assert "instructor_token: must be 16 to 256 characters" in done.stderr
    assert "tiny-tok" not in done.stderr
    same = "the-same-token-for-both-roles"
    done = serve("--instructor-token", same, "--observer-token", same)
    assert done.returncode == 2 and "must differ" in done.stderr and same not in done.stderr


def test_without_tokens_it_makes_them_and_prints_login_urls(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("CENTRIFUGE_")}
    server = ServerProcess(tmp_path / "c.db", env=env)
    try:
        urls = {}
        for line in server.output.splitlines():
            role, _, url = line.strip().partition(" login: ")
            if url:
                urls[role] = url
        assert set(urls) == {"instructor", "observer"}
        for role, url in urls.items():
            assert url.startswith(f"{server.base}/?token=")
            token = url.partition("?token=")[2]
            assert len(token) >= 32
            with httpx.Client(base_url=server.base) as c:
                assert c.get("/api/session").status_code == 401
                reply = c.get("/api/session", headers={"Authorization": f"Bearer {token}"})
                assert reply.json() == {"role": role}
            assert httpx.get(url).status_code == 200  # the login page itself
    finally:
        server.stop()


# The image.


def dockerfile() -> list[tuple[str, str]]:
    """(instruction, arguments) with continuation lines joined, comments dropped."""
    joined = DOCKERFILE.read_text().replace("\\\n", " ")
    out = []
    for line in joined.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def test_the_dockerfile_runs_serve_as_a_non_root_user_with_a_health_check():
    steps = dockerfile()
    kinds = [k for k, _ in steps]
    assert steps[0][0] == "FROM" and steps[0][1].startswith("python:3.") and "slim" in steps[0][1]
    user = [arg for kind, arg in steps if kind == "USER"]
    assert user and user[-1] not in ("root", "0")
    # Everything after the last USER runs unprivileged, and nothing is installed after it.
    assert "RUN" not in kinds[kinds.index("USER") :]
    health = next(arg for kind, arg in steps if kind == "HEALTHCHECK")
    assert "/api/health" in health and "127.0.0.1:8000" in health
    command = json.loads(next(arg for kind, arg in steps if kind == "CMD"))
    assert command[:2] == ["centrifuge", "serve"]
    assert command[command.index("--host") + 1] == "0.0.0.0"
    assert command[command.index("--port") + 1] == "8000" and "EXPOSE" in kinds
    assert "pip install ." in " ".join(arg for kind, arg in steps if kind == "RUN")
    text = DOCKERFILE.read_text()
    assert "TOKEN=" not in text.replace("TOKEN=...", "")  # no token is baked into the image


def copied_sources() -> list[str]:
    """What the Dockerfile COPYs into the build, in order."""
    paths = []
    for kind, arg in dockerfile():
        if kind == "COPY":
            *sources, _ = shlex.split(arg)
            paths += sources
    return paths


def unprivileged(python: Path) -> tuple[int, int] | None:
    """uid and gid of `nobody` when the tests run as root and it can run this interpreter."""
    if os.geteuid() != 0:
        return None
    try:
        probe = subprocess.run([python, "-c", "pass"], user=NOBODY, group=NOBODY, timeout=30)
    except OSError:  # e.g. the interpreter lives in root's home
        return None
    return (NOBODY, NOBODY) if probe.returncode == 0 else None


def test_the_image_steps_work_in_a_fresh_environment():
    """The Dockerfile's COPY list, `pip install .` (here: the wheel, dependencies from this
    environment) and its CMD, in a new virtual environment; run as `nobody` when the tests run
    as root and it can (not being root is already the check otherwise). The dashboard must then
    come from the installed data files."""
    work = Path(tempfile.mkdtemp(prefix="centrifuge-image-"))
    try:
        work.chmod(0o755)
        src = work / "src"
        src.mkdir()
        for name in copied_sources():
            source = REPO / name
            if source.is_dir():
                shutil.copytree(source, src / name, ignore=shutil.ignore_patterns("__pycache__"))
            else:
                shutil.copy2(source, src / name)
        wheels = work / "wheels"
        pip = [sys.executable, "-m", "pip"]
        subprocess.run([*pip, "wheel", "-q", "--no-deps", "-w", wheels, src], check=True)
        (wheel,) = wheels.glob("*.whl")
        shipped = set(zipfile.ZipFile(wheel).namelist())
        data = "centrifuge_console-0.1.0.data/data/share/centrifuge-console/static"
        for f in (REPO / "static").rglob("*"):
            if f.is_file():
                assert f"{data}/{f.relative_to(REPO / 'static').as_posix()}" in shipped, f

        venv = work / "venv"
        subprocess.run([sys.executable, "-m", "venv", "--without-pip", venv], check=True)
        python = venv / "bin" / "python"
        subprocess.run(
            [*pip, "--python", python, "install", "-q", "--no-deps", "--no-index", wheel],
            check=True,
        )
        site = subprocess.run(
            [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
        deps = Path(httpx.__file__).resolve().parents[1]  # this environment's site-packages
        Path(site, "deps-of-the-test-environment.pth").write_text(f"{deps}\n")
        data_dir = work / "data"
        data_dir.mkdir()
        popen: dict = {"cwd": work}
        if (nobody := unprivileged(python)) is not None:
            os.chown(data_dir, *nobody)
            popen.update(user=nobody[0], group=nobody[1])

        command = json.loads(next(arg for kind, arg in dockerfile() if kind == "CMD"))
        command[command.index("--port") + 1] = "0"
        command[command.index("--db") + 1] = str(data_dir / "console.db")
        command[0] = str(venv / "bin" / command[0])
        env = {
            "PATH": f"{venv / 'bin'}:/usr/bin:/bin",
            "HOME": str(data_dir),
            "CENTRIFUGE_INSTRUCTOR_TOKEN": INSTRUCTOR,
            "CENTRIFUGE_OBSERVER_TOKEN": OBSERVER,
        }
        server = ServerProcess(command=command, env=env, **popen)
        try:
            page = httpx.get(f"{server.base}/")
            assert page.status_code == 200 and page.text == (REPO / "static/index.html").read_text()
            assert httpx.get(f"{server.base}/static/index.html").text == page.text
            with server.client() as api:
                assert api.get("/api/session").json() == {"role": "instructor"}
        finally:
            server.stop()
        assert (data_dir / "console.db").exists()
        found = subprocess.run(
            [python, "-c", "from app.webroot import static_folder; print(static_folder())"],
            capture_output=True, text=True, check=True, cwd=work,
        ).stdout.strip()  # fmt: skip
        assert found == str(venv / "share" / "centrifuge-console" / "static")
    finally:
        shutil.rmtree(work, ignore_errors=True)
