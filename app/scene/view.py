"""`SceneView`: the viser server, what it shows (live run, plan, replay) and the publisher thread.

Threading: the 5 ms loop never calls into the view. The publisher thread polls `latest()` (which
must be O(1) and never block, e.g. returning an attribute the loop rebinds every tick: a reference
read is atomic under the GIL) at `rate_hz` and sends one `server.atomic()` batch per update. The
view's own lock serialises the publisher with `show`, `preview`, `replay` and `clear_preview`
(called from request threads); the loop never takes it.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Literal

import numpy as np
import viser

from app.scene import timeline as tl
from app.scene.layout import Dimensions, dimensions
from app.scene.nodes import MachineScene
from app.telemetry import Frame
from core import kinematics as kin
from core.errors import InvalidInput, Issue
from core.machine import Machine
from core.trajectory import Trajectory

log = logging.getLogger(__name__)

ViewMode = Literal["empty", "still", "live", "timeline"]
MAX_RATE_HZ = 60.0


class SceneView:
    """The 3D view of one machine, served by viser on host:port (port 0: a free one).

    Bind it to 127.0.0.1 and reach it through `app.view_proxy.mount_view`: viser itself has no
    authentication.
    """

    def __init__(
        self,
        machine: Machine,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        rate_hz: float = 30.0,
        trail_s: float = 4.0,
    ) -> None:
        issues = []
        if not 1.0 <= rate_hz <= MAX_RATE_HZ:
            issues.append(Issue("rate_hz", rate_hz, f"must be between 1 and {MAX_RATE_HZ:g} Hz"))
        if not 0.0 <= trail_s <= 60.0:
            issues.append(Issue("trail_s", trail_s, "must be between 0 and 60 s"))
        if not 0 <= port <= 65535:
            issues.append(Issue("port", port, "must be between 0 and 65535"))
        if issues:
            raise InvalidInput("scene view", issues)
        self.machine = machine
        self.dims: Dimensions = dimensions(machine)
        self.rate_hz = rate_hz
        self.trail_s = trail_s
        self.server = viser.ViserServer(host=host, port=port, label=machine.name, verbose=False)
        # No share button: a public tunnel would bypass the console's authentication (the proxy
        # also drops share requests).
        self.server.gui.configure_theme(show_share_button=False)
        self.nodes = MachineScene(self.server.scene, machine, self.dims)
        self._head_offset = machine.body_points_m["head"]
        self._set_camera()
        self._trail_box = (
            self.server.gui.add_checkbox("Head trail", initial_value=True) if trail_s > 0 else None
        )
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._mode: ViewMode = "empty"
        self._drawn: object = None
        self._live_trail: deque[np.ndarray] = deque(maxlen=max(int(trail_s * rate_hz), 1))
        self._timeline: tl.Timeline | None = None
        self._controls: TimelineControls | None = None
        self._played_at = time.monotonic()
        self._last_error = ""
        self.publishes = 0
        """Batches sent so far (each one full pose update)."""
        with self.server.atomic():
            self.nodes.pose(machine.park(), (0.0, 0.0, 1.0), "")

    @property
    def port(self) -> int:
        """The port viser listens on."""
        return self.server.get_port()

    @property
    def mode(self) -> ViewMode:
        """What was drawn last: nothing yet, a still (`show`), live telemetry, or a timeline."""
        return self._mode

    @property
    def timeline(self) -> tl.Timeline | None:
        """The loaded plan or replay, if any."""
        return self._timeline

    @property
    def controls(self) -> TimelineControls | None:
        """The GUI of the loaded timeline (slider, play), if any."""
        return self._controls

    @property
    def live_seq(self) -> int | None:
        """`seq` of the telemetry frame drawn last, while the view shows live telemetry."""
        return self._drawn if self._mode == "live" else None  # type: ignore[return-value]

    def start(self, latest: Callable[[], Frame | None]) -> None:
        """Start the publisher thread; `latest()` returns the newest telemetry frame or None."""
        if self._thread is not None:
            raise RuntimeError("the scene publisher is already running")
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._run, args=(latest,), name="scene-publisher", daemon=True
        )
        self._thread.start()

    def stop(self) -> None:
        """Stop the publisher and the viser server. Safe to call twice."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self.server.stop()

    def __enter__(self) -> SceneView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def show(self, q: Sequence[float], felt_g: Sequence[float], label: str = "") -> None:
        """Draw one pose: joints q (rad), felt G (pilot frame, G) and a readout text.

        While the publisher runs it redraws at its rate, so this is for a view without `start`
        (stills, tests, benchmarks).
        """
        q, felt_g = tuple(map(float, q)), tuple(map(float, felt_g))
        issues = []
        if len(q) != self.machine.n_axes:
            issues.append(Issue("q", None, f"must have {self.machine.n_axes} angles, got {len(q)}"))
        if len(felt_g) != 3:
            issues.append(Issue("felt_g", None, f"must have 3 components, got {len(felt_g)}"))
        if issues:
            raise InvalidInput("show", issues)
        with self._lock:
            self._draw("still", None, q, felt_g, label, np.empty((0, 3)))

    def preview(self, trajectory: Trajectory, *, title: str = "planned run") -> None:
        """Load a plan to scrub through with the timeline slider while the machine is idle."""
        if trajectory.machine != self.machine:
            shown = self.machine.name
            wrong = Issue("machine", trajectory.machine.name, f"this view shows {shown}")
            raise InvalidInput("preview", [wrong])
        self._load(tl.from_trajectory(trajectory, title=title))

    def replay(
        self,
        t: np.ndarray,
        q: np.ndarray,
        felt: np.ndarray,
        phase: Sequence[str] | np.ndarray,
        *,
        title: str = "recorded run",
    ) -> None:
        """Load a recorded run (t s, q rad (N, n_axes), felt G (N, 3), phase names or codes)."""
        self._load(tl.from_run(self.machine, t, q, felt, phase, title=title))

    def clear_preview(self) -> None:
        """Drop the plan or replay; the view goes back to the latest telemetry."""
        with self._lock:
            self._timeline = None
            if self._controls is not None:
                self._controls.remove()
                self._controls = None

    def publish(self, frame: Frame | None) -> bool:
        """One update given the latest telemetry frame (what the publisher thread does at its
        rate); True when a batch was sent. Live telemetry wins while a run is active (state !=
        idle) or when nothing is loaded; otherwise the timeline is shown."""
        now = time.monotonic()
        elapsed, self._played_at = now - self._played_at, now
        with self._lock:
            live = frame is not None and (frame.state != "idle" or self._timeline is None)
            if self._controls is not None:
                self._controls.pause(frame is not None and frame.state != "idle")
            if live:
                return self._publish_frame(frame)
            if self._timeline is not None:
                return self._publish_timeline(self._timeline, elapsed)
            return False

    def _load(self, timeline: tl.Timeline) -> None:
        with self._lock:
            if self._controls is not None:
                self._controls.remove()
            self._timeline = timeline
            self._controls = TimelineControls(self.server.gui, timeline)

    def _publish_frame(self, frame: Frame) -> bool:
        if self._mode == "live" and self._drawn == frame.seq:
            return False
        if self._mode != "live":
            self._live_trail.clear()
        self._live_trail.append(kin.body_point_position(self.machine, frame.q, self._head_offset))
        felt = (frame.gx, frame.gy, frame.gz)
        where = frame.phase or frame.state
        if frame.state in ("estop", "fault"):
            where = f"{frame.state.upper()} {frame.phase or ''}".strip()
        text = f"{frame.g:.2f} G | Gz {frame.gz:+.2f} | {where}"
        self._draw("live", frame.seq, frame.q, felt, text, np.array(self._live_trail))
        return True

    def _publish_timeline(self, timeline: tl.Timeline, elapsed: float) -> bool:
        controls = self._controls
        assert controls is not None
        controls.advance(elapsed)
        i = timeline.index_at(controls.time)
        key = (id(timeline), i)
        if self._mode == "timeline" and self._drawn == key:
            return False
        felt = timeline.felt[i]
        text = (
            f"{timeline.kind} t = {timeline.t[i]:.2f} s | {np.linalg.norm(felt):.2f} G | "
            f"Gz {felt[2]:+.2f} | {timeline.phase[i]}"
        )
        trail = timeline.trail(i, self.trail_s, spacing_s=1.0 / self.rate_hz)
        self._draw("timeline", key, timeline.q[i], felt, text, trail)
        return True

    def _draw(
        self,
        mode: ViewMode,
        key: object,
        q: Sequence[float],
        felt: Sequence[float],
        text: str,
        trail: np.ndarray,
    ) -> None:
        shown = self._trail_box is not None and self._trail_box.value
        with self.server.atomic():
            self.nodes.pose(q, felt, text)
            self.nodes.draw_trail(trail if shown else trail[:0])
        self._mode, self._drawn = mode, key
        self.publishes += 1

    def _run(self, latest: Callable[[], Frame | None]) -> None:
        period = 1.0 / self.rate_hz
        due = time.monotonic()
        while not self._stop.is_set():
            try:
                self.publish(latest())
            except Exception as exc:  # a view fault must never stop the view, nor reach the loop
                if str(exc) != self._last_error:
                    log.exception("scene publish failed")
                    self._last_error = str(exc)
            due += period
            delay = due - time.monotonic()
            if delay < 0.0:
                # Late (a slow client, a busy CPU): skip the missed updates instead of bursting.
                due, delay = time.monotonic(), 0.0
            self._stop.wait(delay)

    def _set_camera(self) -> None:
        # From 35 deg above the horizon, far enough for the sphere around everything the machine
        # sweeps to fill 90 % of the (vertical) field of view.
        d = self.dims
        top = self.machine.d2 + d.gondola_radius
        look_at = np.array([0.0, 0.0, 0.5 * (d.ground_z + top)])
        radius = float(np.hypot(d.extent, 0.5 * (top - d.ground_z)))
        camera = self.server.initial_camera
        distance = radius / np.sin(0.45 * camera.fov)
        azimuth, elevation = np.radians(-60.0), np.radians(35.0)
        offset = np.array(
            [
                np.cos(elevation) * np.cos(azimuth),
                np.cos(elevation) * np.sin(azimuth),
                np.sin(elevation),
            ]
        )
        camera.position = tuple(look_at + distance * offset)
        camera.look_at = tuple(look_at)
        camera.up = (0.0, 0.0, 1.0)


class TimelineControls:
    """The slider, play box and title of a loaded timeline, in one GUI folder."""

    def __init__(self, gui: viser.GuiApi, timeline: tl.Timeline) -> None:
        self._timeline = timeline
        step = float(np.min(np.diff(timeline.t))) if len(timeline.t) > 1 else 1.0
        self._folder = gui.add_folder("Plan" if timeline.kind == "plan" else "Replay")
        with self._folder:
            gui.add_markdown(f"**{timeline.title}** ({timeline.end:.1f} s)")
            self.slider = gui.add_slider(
                "t [s]",
                min=timeline.start,
                max=max(timeline.end, timeline.start + step),
                step=step,
                initial_value=timeline.start,
            )
            self.play = gui.add_checkbox("Play", initial_value=False)
            self._note = gui.add_markdown("")
        self._paused = False

    @property
    def time(self) -> float:
        return float(self.slider.value)

    def advance(self, seconds: float) -> None:
        """Move the slider on by wall-clock seconds while Play is ticked; stop at the end."""
        if not self.play.value or self._paused:
            return
        value = min(self.time + seconds, self._timeline.end)
        self.slider.value = value
        if value >= self._timeline.end:
            self.play.value = False

    def pause(self, paused: bool) -> None:
        """Grey the controls out while a run is live."""
        if paused == self._paused:
            return
        self._paused = paused
        self.slider.disabled = paused
        self.play.disabled = paused
        self._note.content = (
            "*Live run: the timeline resumes when the machine is idle.*" if paused else ""
        )

    def remove(self) -> None:
        self._folder.remove()
