"""The viser scene graph of one machine: built once, then posed from joint angles and felt G.

The link frames form a chain of nodes, each the child of the previous (`/machine/arm/roll/pitch` on
the CFS, `/machine/arm/yaw/roll/pitch` on the SDT), so a joint update sets only that node's local
transform: the DH link transform A_i(q_i). Parts hang below the link they move with. The arrow and
the trail are redrawn on every pose; everything else is static.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import viser
import viser.transforms as vtf

from app.scene.layout import Dimensions, Part, Rgb, machine_parts, ring_mesh
from core import kinematics as kin
from core.machine import Machine

ROOT = "/machine"

GREEN: Rgb = (40, 180, 70)
YELLOW: Rgb = (240, 200, 30)
RED: Rgb = (220, 40, 40)
G_LEVELS: tuple[tuple[float, Rgb], ...] = ((4.0, GREEN), (7.0, YELLOW), (math.inf, RED))
"""Arrow colour by |G|: green below 4 G, yellow below 7 G, red from 7 G."""

TRAIL: Rgb = (80, 160, 255)


def g_color(g: float) -> Rgb:
    """The colour of the G level |G| (in G) falls into."""
    return next(color for limit, color in G_LEVELS if g < limit)


def dh_pose(
    theta: float, d: float, a: float, alpha: float
) -> tuple[tuple[float, float, float, float], tuple[float, float, float]]:
    """The standard DH link A = Rz(theta) Tz(d) Tx(a) Rx(alpha) as (wxyz, position).

    The rotation Rz(theta) Rx(alpha) is the quaternion product (c_t, 0, 0, s_t)(c_a, s_a, 0, 0)
    with half angles; the translation is Rz(theta) (a, 0, 0) + (0, 0, d).
    """
    ct, st = math.cos(theta / 2.0), math.sin(theta / 2.0)
    ca, sa = math.cos(alpha / 2.0), math.sin(alpha / 2.0)
    wxyz = (ct * ca, ct * sa, st * sa, st * ca)
    return wxyz, (a * math.cos(theta), a * math.sin(theta), d)


@dataclass(frozen=True)
class _Link:
    theta_offset: float
    d: float
    a: float
    alpha: float


class MachineScene:
    """Handles of one machine's nodes and the one place that poses them.

    `links[i]` is the frame node of DH link i + 1; its local transform is A_{i+1}(q_{i+1}).
    """

    def __init__(self, scene: viser.SceneApi, machine: Machine, dims: Dimensions) -> None:
        self.machine = machine
        self.dims = dims
        self._dh = tuple(
            _Link(math.radians(r.theta_offset_deg), r.d_m, r.a_m, math.radians(r.alpha_deg))
            for r in machine.dh
        )
        self._head = np.asarray(machine.body_points_m["head"], dtype=float)
        self.base = scene.add_frame(ROOT, show_axes=False)
        paths = [ROOT]
        links = []
        for name in machine.axis_names:
            paths.append(f"{paths[-1]}/{name}")
            links.append(scene.add_frame(paths[-1], show_axes=False))
        self.links: tuple[viser.FrameHandle, ...] = tuple(links)
        self.parts = {
            part.name: _add_part(scene, f"{paths[part.link]}/{part.name}", part)
            for part in machine_parts(machine, dims)
        }
        self.ground = scene.add_grid(
            "/ground",
            width=2.4 * dims.extent,
            height=2.4 * dims.extent,
            plane="xy",
            cell_size=0.5 if dims.extent < 5.0 else 1.0,
            section_size=2.5 if dims.extent < 5.0 else 5.0,
            position=(0.0, 0.0, dims.ground_z),
        )
        pilot = paths[-1]
        shaft = 0.03 * dims.gondola_radius
        self.arrow = scene.add_arrows(
            f"{pilot}/felt_g",
            points=np.zeros((1, 2, 3), dtype=np.float32),
            colors=np.array(GREEN, dtype=np.uint8),
            shaft_radius=shaft,
            head_radius=2.5 * shaft,
            head_length=8.0 * shaft,
        )
        rest = kin.link_frames(machine, machine.park())
        above = np.array([machine.a1, 0.0, machine.d2 + 1.3 * dims.gondola_radius, 1.0])
        self.label = scene.add_label(
            f"{paths[1]}/readout",
            "",
            position=tuple((np.linalg.inv(rest[1]) @ above)[:3]),
            anchor="bottom-center",
            font_screen_scale=1.3,
        )
        self.trail = scene.add_line_segments(
            "/trail",
            points=np.zeros((1, 2, 3), dtype=np.float32),
            colors=np.array(TRAIL, dtype=np.uint8),
            thickness=2.0,
            thickness_units="screen",
            visible=False,
        )

    def arrow_points(self, felt_g: Sequence[float]) -> np.ndarray:
        """Arrow (1, 2, 3) in the pilot frame: along G, k |G| long, its tip at the top of the head
        (so the body does not hide it; the force presses the head toward the seat)."""
        g = np.asarray(felt_g, dtype=float)
        magnitude = float(np.linalg.norm(g))
        direction = g / magnitude if magnitude > 0.0 else g
        tip = self._head - self.dims.head_radius * direction
        tail = tip - self.dims.arrow_m_per_g * g
        return np.array([[tail, tip]], dtype=np.float32)

    def pose(self, q: Sequence[float], felt_g: Sequence[float], text: str) -> None:
        """Joint angles q (rad), felt G (pilot frame, G) and the readout, in one go.

        Call inside `server.atomic()` so clients apply the whole pose at once.
        """
        for node, link, angle in zip(self.links, self._dh, q, strict=True):
            wxyz, position = dh_pose(angle + link.theta_offset, link.d, link.a, link.alpha)
            node.wxyz = wxyz
            node.position = position
            _yield_gil()
        self.arrow.points = self.arrow_points(felt_g)
        self.arrow.colors = np.array(g_color(math.hypot(*felt_g)), dtype=np.uint8)
        _yield_gil()
        self.label.text = text

    def draw_trail(self, points: np.ndarray) -> None:
        """The head's recent path (N, 3) in the base frame; hidden below two points."""
        if len(points) < 2:
            self.trail.visible = False
            return
        pts = np.asarray(points, dtype=np.float32)
        self.trail.points = np.stack([pts[:-1], pts[1:]], axis=1)
        self.trail.visible = True


def _yield_gil() -> None:
    # A pose costs about 0.4 ms of Python in viser's setters. Releasing the GIL between nodes lets
    # the 5 ms loop thread, if it woke meanwhile, run at once instead of after the whole batch
    # (its p99 lateness with the view at 30 Hz: 1.1 ms without, 0.5 ms with; bench_scene.py).
    # The batch stays atomic for clients: viser holds it until the atomic context ends.
    time.sleep(0)


def _add_part(scene: viser.SceneApi, name: str, part: Part) -> viser.SceneNodeHandle:
    wxyz = vtf.SO3.from_matrix(part.pose[:3, :3]).wxyz
    position = part.pose[:3, 3]
    common = {"wxyz": wxyz, "position": position}
    if part.shape == "box":
        return scene.add_box(
            name, color=part.color, dimensions=part.size, opacity=part.opacity, **common
        )
    if part.shape == "cylinder":
        radius, height = part.size
        return scene.add_cylinder(
            name, radius=radius, height=height, color=part.color, opacity=part.opacity, **common
        )
    if part.shape == "sphere":
        return scene.add_icosphere(
            name,
            radius=part.size[0],
            color=part.color,
            opacity=part.opacity,
            side="double" if part.opacity is not None else "front",
            cast_shadow=part.opacity is None,
            **common,
        )
    vertices, faces = ring_mesh(*part.size)
    return scene.add_mesh_simple(
        name, vertices, faces, color=part.color, opacity=part.opacity, **common
    )
