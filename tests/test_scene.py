"""The 3D view's scene graph, read back from the viser handles on the server side.

Poses are composed here from each node's (wxyz, position) with a quaternion formula of this file
and compared with `core.kinematics.link_frames`; the arrow is compared with the felt G written
independently in the base frame from the arm state alone.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from app.scene import SceneView, dimensions, g_color, machine_parts
from app.scene.nodes import GREEN, RED, YELLOW
from app.telemetry import Frame
from core import kinematics as kin
from core.errors import InvalidInput
from core.machine import load_machine, machine_from_dict
from core.trajectory import PHASES, Trajectory

G0 = 9.80665
MACHINES = {"cfs": load_machine("cfs"), "sdt": load_machine("sdt")}


@pytest.fixture(scope="module", params=["cfs", "sdt"])
def view(request):
    with SceneView(MACHINES[request.param]) as v:
        yield v


def matrix(wxyz) -> np.ndarray:
    w, x, y, z = wxyz
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def local(handle) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = matrix(np.asarray(handle.wxyz, dtype=float))
    out[:3, 3] = handle.position
    return out


def handles(v: SceneView) -> dict:
    n = v.nodes
    every = [n.base, *n.links, *n.parts.values(), n.arrow, n.label, n.trail, n.ground]
    return {h.name: h for h in every}


def world(v: SceneView, name: str) -> np.ndarray:
    """Pose in the scene root, composed along the node names (viser's parent/child rule)."""
    by_name = handles(v)
    pose = np.eye(4)
    path = ""
    for part in name.strip("/").split("/"):
        path += "/" + part
        pose = pose @ local(by_name[path])
    return pose


def random_q(machine, n, seed) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = [-math.pi if a.continuous else a.limits_rad.min for a in machine.axes]
    hi = [math.pi if a.continuous else a.limits_rad.max for a in machine.axes]
    return rng.uniform(lo, hi, (n, machine.n_axes))


def show_fresh(v: SceneView, q, felt, text="") -> None:
    """viser drops a pose update within np.allclose (rtol 1e-5) of the last one it sent, so each
    check first shows a pose far from the one under test."""
    v.show(np.asarray(q) + math.pi / 2, -np.asarray(felt, dtype=float), "")
    v.show(q, felt, text)


def base_frame_g(machine, q1, w, dw) -> np.ndarray:
    """Felt G in the base frame from the arm alone: centripetal a1 w^2 outward, tangential
    -a1 w' along the travel, gravity down; the gondola angles do not enter."""
    radial = np.array([math.cos(q1), math.sin(q1), 0.0])
    travel = np.array([-math.sin(q1), math.cos(q1), 0.0])
    return (machine.a1 * w * w * radial - machine.a1 * dw * travel) / G0 - np.array([0, 0, 1.0])


def make_frame(machine, q, dq=None, *, seq=0, state="running", phase="profile") -> Frame:
    q = tuple(float(x) for x in q)
    dq = tuple(float(x) for x in (dq if dq is not None else np.zeros(len(q))))
    ddq = (0.0,) * len(q)
    s = kin.felt_state(machine, q, dq, ddq)
    return Frame(
        seq=seq,
        t=seq * 0.005,
        state=state,
        phase=phase if state != "idle" else None,
        segment=-1,
        g_cmd=None,
        g=s.g,
        gx=s.gx,
        gy=s.gy,
        gz=s.gz,
        q_cmd=q,
        q=q,
        dq=dq,
        ddq=ddq,
        w=(s.wx, s.wy, s.wz),
        coupling=(s.cx, s.cy, s.cz),
    )


def spin_up(machine, *, seconds=2.0, alpha=1.5) -> Trajectory:
    """Arm at constant angular acceleration, gondola swinging: a plan with known samples."""
    t = np.arange(0.0, seconds, machine.interpolation_period_s)
    n = machine.n_axes
    q, dq, ddq = np.zeros((len(t), n)), np.zeros((len(t), n)), np.zeros((len(t), n))
    q[:, 0], dq[:, 0], ddq[:, 0] = 0.5 * alpha * t * t, alpha * t, alpha
    for j in range(1, n):
        q[:, j] = 0.4 * j * np.sin(t * j)
        dq[:, j] = 0.4 * j * j * np.cos(t * j)
        ddq[:, j] = -0.4 * j**3 * np.sin(t * j)
    phase = np.where(t < seconds / 2, PHASES.index("spinup"), PHASES.index("profile"))
    return Trajectory(machine, t, q, dq, ddq, phase, np.full(len(t), -1), np.full(len(t), np.nan))


def wait_for(predicate, timeout=5.0) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.005)


# The node tree.


@pytest.mark.parametrize(
    ("kind", "links"),
    [
        ("cfs", ["/machine/arm", "/machine/arm/roll", "/machine/arm/roll/pitch"]),
        (
            "sdt",
            [
                "/machine/arm",
                "/machine/arm/yaw",
                "/machine/arm/yaw/roll",
                "/machine/arm/yaw/roll/pitch",
            ],
        ),
    ],
)
def test_link_nodes_are_a_chain_following_the_dh_table(kind, links):
    machine = MACHINES[kind]
    with SceneView(machine) as v:
        assert [h.name for h in v.nodes.links] == links
        assert v.nodes.base.name == "/machine"
        pilot = links[-1]
        expected_link = {"beam": links[0], "ring": links[-2], "felt_g": pilot, "readout": links[0]}
        if machine.has_yaw:
            expected_link["post"] = links[1]
        for part in ("shell", "seat_back", "seat_pan", "torso", "head", "visor", "thigh_left"):
            expected_link[part] = pilot
        by_name = handles(v)
        for part, parent in expected_link.items():
            assert f"{parent}/{part}" in by_name, part


@pytest.mark.parametrize("kind", ["cfs", "sdt"])
def test_composed_node_poses_equal_link_frames(kind):
    machine = MACHINES[kind]
    with SceneView(machine) as v:
        for q in random_q(machine, 100, seed=3):
            show_fresh(v, q, (0.0, 0.0, 1.0))
            frames = kin.link_frames(machine, q)
            for i, node in enumerate(v.nodes.links, start=1):
                np.testing.assert_allclose(world(v, node.name), frames[i], atol=1e-6)
            # The pilot point sits on the yaw axis at the arm tip, d2 above the arm plane.
            pilot = world(v, v.nodes.links[-1].name)[:3, 3]
            expected = [machine.a1 * math.cos(q[0]), machine.a1 * math.sin(q[0]), machine.d2]
            np.testing.assert_allclose(pilot, expected, atol=1e-6)


@pytest.mark.parametrize("kind", ["cfs", "sdt"])
def test_arrow_is_the_felt_g_turned_into_the_base_frame(kind):
    machine = MACHINES[kind]
    rng = np.random.default_rng(4)
    k = dimensions(machine).arrow_m_per_g
    with SceneView(machine) as v:
        for q in random_q(machine, 100, seed=5):
            w, dw = rng.uniform(-4.0, 4.0), rng.uniform(-3.0, 3.0)
            dq, ddq = np.zeros_like(q), np.zeros_like(q)
            dq[0], ddq[0] = w, dw
            felt = kin.felt_g(machine, q, dq, ddq)
            show_fresh(v, q, felt)
            pose = world(v, v.nodes.arrow.name)
            tail, tip = (pose[:3, :3] @ p + pose[:3, 3] for p in v.nodes.arrow.points[0])
            wanted = base_frame_g(machine, q[0], w, dw)
            np.testing.assert_allclose(tip - tail, k * wanted, atol=1e-6)
            assert np.linalg.norm(tip - tail) == pytest.approx(k * np.linalg.norm(wanted), abs=1e-6)
            # Tip on top of the head, the arrow coming in along G.
            head = world(v, v.nodes.links[-1].name)[:3, 3]
            r = dimensions(machine).head_radius
            np.testing.assert_allclose(head - tip, r * wanted / np.linalg.norm(wanted), atol=1e-6)


def test_arrow_colour_follows_the_g_level(view):
    for g, colour in (
        (1.0, GREEN),
        (3.99, GREEN),
        (4.0, YELLOW),
        (6.99, YELLOW),
        (7.0, RED),
        (9.5, RED),
    ):
        assert g_color(g) == colour
        show_fresh(view, view.machine.park(), (0.0, 0.6 * g, 0.8 * g))
        assert tuple(view.nodes.arrow.colors) == colour


def test_label_shows_the_text_given(view):
    show_fresh(view, view.machine.park(), (0.0, 0.0, 1.0), "1.00 G | Gz +1.00 | idle")
    assert view.nodes.label.text == "1.00 G | Gz +1.00 | idle"


# Geometry from the machine description.


@pytest.mark.parametrize(("kind", "a1", "d2"), [("cfs", 5.5, 0.0), ("sdt", 3.1, 2.6)])
def test_parts_are_sized_from_the_machine(kind, a1, d2):
    data = MACHINES[kind].to_contract()
    data["dh"][0]["a_m"] = a1
    if kind == "sdt":
        data["dh"][1]["d_m"] = d2
    machine = machine_from_dict(data)
    dims = dimensions(machine)
    rest = kin.link_frames(machine, machine.park())
    parts = {p.name: p for p in machine_parts(machine)}

    def base(name):
        return rest[parts[name].link] @ parts[name].pose

    centre = np.array([a1, 0.0, d2])
    for side, sign in (("front", 1.0), ("back", -1.0)):
        # On the roll axis (tangential at rest, the pilot faces the travel +y), between the ring
        # and the fork, before and behind the gondola centre.
        bearing = base(f"roll_bearing_{side}")[:3, 3] - centre
        np.testing.assert_allclose(bearing[[0, 2]], 0.0, atol=1e-9)
        assert dims.ring_radius < sign * bearing[1] < dims.yoke_reach
    beam = parts["beam"].size[2]
    if kind == "sdt":
        assert beam == pytest.approx(a1)
        assert parts["post"].size[2] == pytest.approx(d2 - dims.yoke_reach)
    else:
        assert beam == pytest.approx(a1 - dims.yoke_reach)
    np.testing.assert_allclose(base("shell")[:3, 3], centre, atol=1e-12)
    assert dims.ground_z < min(0.0, d2 - dims.yoke_reach)


@pytest.mark.parametrize("kind", ["cfs", "sdt"])
def test_pilot_faces_along_minus_x_of_the_pilot_frame(kind):
    machine = MACHINES[kind]
    parts = {p.name: p for p in machine_parts(machine)}
    head, visor = parts["head"].pose[:3, 3], parts["visor"].pose[:3, 3]
    assert visor[0] < head[0] and abs(visor[1]) < 1e-12 and abs(visor[2]) < 1e-12
    # Body points of the machine: the torso below the head (+z), the shins reach the feet.
    assert parts["torso"].pose[2, 3] > head[2]
    shin = parts["shin_left"]
    end = shin.pose[:3, 3] + shin.pose[:3, 2] * shin.size[1] / 2
    feet = np.asarray(machine.body_points_m["feet"])
    np.testing.assert_allclose(end[[0, 2]], feet[[0, 2]], atol=1e-12)
    # At rest the face looks along the direction of travel (+y of the base frame).
    rest = kin.link_frames(machine, machine.park())[-1]
    np.testing.assert_allclose(
        rest[:3, :3] @ (visor - head) / np.linalg.norm(visor - head), [0, 1, 0], atol=1e-12
    )


@pytest.mark.parametrize("kind", ["cfs", "sdt"])
def test_initial_camera_sees_the_whole_machine(kind):
    machine = MACHINES[kind]
    with SceneView(machine) as v:
        camera = v.server.initial_camera
        position, look_at = np.asarray(camera.position), np.asarray(camera.look_at)
        dims = v.dims
        assert np.hypot(*position[:2]) > dims.extent and position[2] > machine.d2
        view_dir = (look_at - position) / np.linalg.norm(look_at - position)
        half_fov = camera.fov / 2
        for angle in np.linspace(0, 2 * math.pi, 36, endpoint=False):
            for z in (dims.ground_z, machine.d2 + dims.gondola_radius):
                p = np.array([dims.extent * math.cos(angle), dims.extent * math.sin(angle), z])
                to_p = (p - position) / np.linalg.norm(p - position)
                assert math.acos(np.clip(to_p @ view_dir, -1, 1)) < half_fov


# Live telemetry from the publisher thread.


def test_publisher_draws_the_latest_frame_and_its_head_trail():
    machine = MACHINES["cfs"]
    with SceneView(machine, rate_hz=60.0, trail_s=1.0) as v:
        holder = {"frame": None}
        v.start(lambda: holder["frame"])
        drawn = []
        for seq, q1 in enumerate(np.linspace(0.0, 1.0, 6), start=1):
            q = (q1, 0.3 * q1, -0.2 * q1)
            holder["frame"] = make_frame(machine, q, (2.0, 0.0, 0.0), seq=seq)
            wait_for(lambda s=seq: v.mode == "live" and v.live_seq == s)
            np.testing.assert_allclose(
                world(v, v.nodes.links[-1].name), kin.link_frames(machine, q)[-1], atol=1e-6
            )
            drawn.append([machine.a1 * math.cos(q1), machine.a1 * math.sin(q1), 0.0])
        f = holder["frame"]
        assert v.nodes.label.text == f"{f.g:.2f} G | Gz {f.gz:+.2f} | profile"
        segments = v.nodes.trail.points
        path = np.concatenate([segments[:, 0], segments[-1:, 1]])
        np.testing.assert_allclose(path, drawn, atol=1e-5)
        assert v.nodes.trail.visible
        count = v.publishes
        time.sleep(0.1)
        assert v.publishes == count, "an unchanged frame must not be sent again"
    assert not any(t.name == "scene-publisher" for t in threading.enumerate())


def test_publisher_labels_an_estop():
    machine = MACHINES["sdt"]
    with SceneView(machine) as v:
        frame = make_frame(machine, machine.park(), seq=7, state="estop", phase="estop")
        v.start(lambda: frame)
        wait_for(lambda: v.live_seq == 7)
        assert v.nodes.label.text.endswith("| ESTOP estop")


# Preview and replay.


def test_preview_scrubs_through_the_plan():
    machine = MACHINES["cfs"]
    plan = spin_up(machine)
    k = dimensions(machine).arrow_m_per_g
    with SceneView(machine, trail_s=0.5) as v:
        v.preview(plan, title="spin-up")
        assert v.publish(None) and v.mode == "timeline"
        for i in (0, 57, 200, len(plan) - 1):
            v.controls.slider.value = float(plan.t[i])
            v.publish(None)
            np.testing.assert_allclose(
                world(v, v.nodes.links[-1].name), kin.link_frames(machine, plan.q[i])[-1], atol=1e-6
            )
            tail, tip = v.nodes.arrow.points[0]
            np.testing.assert_allclose(tip - tail, k * plan.felt[i], atol=1e-6)
            phase = plan.phase_names()[i]
            assert v.nodes.label.text.startswith(f"plan t = {plan.t[i]:.2f} s")
            assert v.nodes.label.text.endswith(phase)
        # Trail: planned head positions over the last 0.5 s, about one per publish (30 Hz),
        # ending at the current sample.
        segments = v.nodes.trail.points
        path = np.concatenate([segments[:, 0], segments[-1:, 1]])
        head = kin.body_point_position(machine, plan.q, (0.0, 0.0, 0.0))
        at = [int(np.argmin(np.linalg.norm(head - p, axis=1))) for p in path]
        np.testing.assert_allclose(path, head[at], atol=1e-5)
        assert at[-1] == len(plan) - 1 and plan.t[-1] - plan.t[at[0]] <= 0.5 + 1e-9
        assert np.all(np.diff(plan.t[at]) > 0) and np.all(np.diff(plan.t[at]) <= 1 / 30 + 0.005)
        assert plan.t[-1] - plan.t[at[0]] > 0.5 - machine.interpolation_period_s
        assert not v.publish(None), "the same sample is not sent twice"


def test_play_moves_the_slider_on_and_stops_at_the_end():
    machine = MACHINES["sdt"]
    plan = spin_up(machine, seconds=0.5)
    with SceneView(machine) as v:
        v.preview(plan)
        v.controls.play.value = True
        v.publish(None)
        time.sleep(0.05)
        v.publish(None)
        assert v.controls.time > plan.t[0]
        time.sleep(0.5)
        v.publish(None)
        assert v.controls.time == pytest.approx(plan.t[-1])
        assert not v.controls.play.value


def test_live_run_takes_over_from_the_preview_and_gives_it_back():
    machine = MACHINES["cfs"]
    plan = spin_up(machine)
    with SceneView(machine) as v:
        v.preview(plan)
        v.controls.slider.value = float(plan.t[100])
        holder = {"frame": make_frame(machine, (2.0, 0.5, 0.1), seq=1)}
        v.start(lambda: holder["frame"])
        wait_for(lambda: v.mode == "live")
        assert v.controls.slider.disabled
        np.testing.assert_allclose(
            world(v, v.nodes.links[-1].name),
            kin.link_frames(machine, (2.0, 0.5, 0.1))[-1],
            atol=1e-6,
        )
        holder["frame"] = make_frame(machine, machine.park(), seq=2, state="idle")
        wait_for(lambda: v.mode == "timeline")
        assert not v.controls.slider.disabled
        np.testing.assert_allclose(
            world(v, v.nodes.links[-1].name), kin.link_frames(machine, plan.q[100])[-1], atol=1e-6
        )
        v.clear_preview()
        wait_for(lambda: v.mode == "live")
        assert v.controls is None and v.timeline is None


def test_replay_of_a_recorded_run():
    machine = MACHINES["sdt"]
    plan = spin_up(machine)
    with SceneView(machine) as v:
        v.replay(plan.t, plan.q, plan.felt, plan.phase_names(), title="run 12")
        v.controls.slider.value = float(plan.t[150]) + 0.002  # between samples: the one before
        v.publish(None)
        assert v.timeline.kind == "replay"
        np.testing.assert_allclose(
            world(v, v.nodes.links[-1].name), kin.link_frames(machine, plan.q[150])[-1], atol=1e-6
        )
        assert v.nodes.label.text.startswith(f"replay t = {plan.t[150]:.2f} s")


def test_replay_rejects_bad_arrays_naming_them_and_keeps_what_was_loaded():
    machine = MACHINES["cfs"]
    plan = spin_up(machine)
    with SceneView(machine) as v:
        v.preview(plan, title="kept")
        t = plan.t.copy()
        t[10] = t[9]
        with pytest.raises(InvalidInput) as err:
            v.replay(t, plan.q[:, :2], plan.felt, ["profile"] * (len(t) - 1) + ["orbit"])
        fields = [issue.field for issue in err.value.issues]
        assert fields == ["t[10]", "q", "phase[399]"]
        assert "orbit" in str(err.value)
        assert v.timeline.title == "kept"
        for codes in (np.full(len(plan.t), 17), np.full(len(plan.t), np.nan), [None] * len(t)):
            with pytest.raises(InvalidInput, match=r"phase\[0\]"):
                v.replay(plan.t, plan.q, plan.felt, codes)


def test_bad_settings_and_poses_are_refused():
    with pytest.raises(InvalidInput) as err:
        SceneView(MACHINES["cfs"], rate_hz=120.0, trail_s=-1.0)
    assert [i.field for i in err.value.issues] == ["rate_hz", "trail_s"]
    with SceneView(MACHINES["cfs"]) as v:
        with pytest.raises(InvalidInput, match="q: must have 3 angles, got 4"):
            v.show((0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
        with pytest.raises(InvalidInput, match="machine"):
            v.preview(spin_up(MACHINES["sdt"]))
        v.start(lambda: None)
        with pytest.raises(RuntimeError, match="already running"):
            v.start(lambda: None)
