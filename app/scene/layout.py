"""The machine's parts as primitives, sized and placed from its description (no viser here).

Every part belongs to one link of the DH chain (0 = base, i = link frame i) and carries its pose in
that link's frame. Parts are described where that is easy to read, at rest in the base frame (z up,
arm along +x), and converted to the link frame with the rest pose of `core.kinematics.link_frames`;
the gondola parts are written in the pilot frame directly (x face to back, y left to right,
z head to pelvis). Sizes: the arm from a1, the SDT yaw post from d2, the gondola and the pilot
figure from the body points (head, heart, feet), so the figure fits what the machine says of a
person.
Lengths in metres; cylinders and rings have their axis along their local z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from core import kinematics as kin
from core.machine import Machine

Shape = Literal["box", "cylinder", "sphere", "ring"]
Rgb = tuple[int, int, int]

STEEL: Rgb = (110, 130, 150)
FLOOR: Rgb = (170, 170, 170)
RING: Rgb = (230, 140, 40)
SHELL: Rgb = (200, 215, 230)
SEAT: Rgb = (60, 60, 65)
SUIT: Rgb = (95, 110, 70)
SKIN: Rgb = (230, 190, 160)
VISOR: Rgb = (20, 20, 25)


@dataclass(frozen=True, eq=False)
class Part:
    """One primitive. size: box (dx, dy, dz); cylinder (radius, height); sphere (radius,);
    ring (radius, tube radius). pose: 4x4 in the frame of `link`."""

    name: str
    link: int
    shape: Shape
    size: tuple[float, ...]
    pose: np.ndarray
    color: Rgb
    opacity: float | None = None


@dataclass(frozen=True)
class Dimensions:
    """The sizes the scene is drawn with, m (except arrow_m_per_g)."""

    arm_length: float
    beam_section: float
    hub_radius: float
    gondola_radius: float
    ring_radius: float
    ring_tube: float
    yoke_reach: float
    """Distance of the roll bearings from the gondola centre."""
    ground_z: float
    head_radius: float
    arrow_m_per_g: float
    """Arrow length per G: the machine's max_g is 1.2 gondola radii long."""

    @property
    def extent(self) -> float:
        """Radius of the circle the whole machine sweeps, m."""
        return self.arm_length + self.yoke_reach + self.beam_section


@dataclass(frozen=True)
class PilotFigure:
    """Key points of the seated pilot in the pilot frame, m, from the machine's body points."""

    head: np.ndarray
    neck: np.ndarray
    pelvis: np.ndarray
    knee: np.ndarray
    feet: np.ndarray
    spine: np.ndarray
    """Unit vector head to pelvis."""
    forward: np.ndarray
    """Unit vector the face looks along (the pilot's -x for the presets)."""
    lateral: np.ndarray
    """Unit vector left to right."""
    unit: float
    """Head-to-heart distance: the figure's proportions are multiples of it."""


def pilot_figure(machine: Machine) -> PilotFigure:
    """Where head, neck, pelvis, knees and feet are, from the head, heart and feet points."""
    points = {k: np.asarray(v, dtype=float) for k, v in machine.body_points_m.items()}
    head, heart, feet = points["head"], points["heart"], points["feet"]
    unit = float(np.linalg.norm(heart - head))
    spine = (heart - head) / unit
    reach = feet - head
    forward = reach - (reach @ spine) * spine
    forward /= np.linalg.norm(forward)
    lateral = np.cross(forward, spine)
    # Seated proportions as multiples of the head-heart distance (0.32 m on the presets): neck
    # 0.16 m and pelvis 0.74 m below the eyes, knee 0.6 of the way to the feet and a little raised.
    pelvis = head + 2.3 * unit * spine
    to_feet = feet - pelvis
    knee = pelvis + 0.62 * (to_feet @ forward) * forward - 0.3 * unit * spine
    return PilotFigure(
        head=head,
        neck=head + 0.5 * unit * spine,
        pelvis=pelvis,
        knee=knee,
        feet=feet,
        spine=spine,
        forward=forward,
        lateral=lateral,
        unit=unit,
    )


def dimensions(machine: Machine) -> Dimensions:
    """Sizes from a1, d2 and the body points."""
    figure = pilot_figure(machine)
    head_radius = 0.36 * figure.unit
    # The shell encloses every body point plus a head's width.
    body = [np.asarray(p, dtype=float) for p in machine.body_points_m.values()]
    gondola_radius = 1.1 * max(float(np.linalg.norm(p - figure.head)) for p in body) + head_radius
    beam = min(max(0.03 * machine.a1, 0.08), 0.3)
    ring_radius = gondola_radius + 0.05
    ring_tube = 0.04 * gondola_radius
    yoke_reach = ring_radius + 2.0 * ring_tube + 0.5 * beam
    # Nothing reaches lower than the fork around the gondola (or the arm plane).
    lowest = min(0.0, machine.d2 - yoke_reach)
    return Dimensions(
        arm_length=machine.a1,
        beam_section=beam,
        hub_radius=2.5 * beam,
        gondola_radius=gondola_radius,
        ring_radius=ring_radius,
        ring_tube=ring_tube,
        yoke_reach=yoke_reach,
        ground_z=lowest - 0.3 * gondola_radius,
        head_radius=head_radius,
        arrow_m_per_g=1.2 * gondola_radius / machine.max_g,
    )


def pose_along(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """4x4 pose at the midpoint of start-end with its local z along the segment."""
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    z = end - start
    z /= np.linalg.norm(z)
    # Any unit vector not parallel to z completes the frame; the bars are square or round.
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x, np.cross(z, x), z
    pose[:3, 3] = (start + end) / 2.0
    return pose


def pose_at(position: np.ndarray, *, z_axis: np.ndarray | None = None) -> np.ndarray:
    """4x4 pose at a point, its local z along z_axis (default: unrotated)."""
    position = np.asarray(position, dtype=float)
    if z_axis is None:
        pose = np.eye(4)
        pose[:3, 3] = position
        return pose
    return pose_along(position - z_axis, position + z_axis)


def ring_mesh(radius: float, tube: float, *, segments: int = 48, sides: int = 10) -> tuple:
    """Vertices (N, 3) float32 and faces (M, 3) uint32 of a torus about the local z axis."""
    u = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)[:, None]
    v = np.linspace(0.0, 2.0 * math.pi, sides, endpoint=False)[None, :]
    r = radius + tube * np.cos(v)
    vertices = np.stack(
        np.broadcast_arrays(r * np.cos(u), r * np.sin(u), tube * np.sin(v)), axis=-1
    ).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(segments), np.arange(sides), indexing="ij")
    a = i * sides + j
    b = ((i + 1) % segments) * sides + j
    c = ((i + 1) % segments) * sides + (j + 1) % sides
    d = i * sides + (j + 1) % sides
    faces = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)]).reshape(-1, 3)
    return vertices.astype(np.float32), faces.astype(np.uint32)


def machine_parts(machine: Machine, dims: Dimensions | None = None) -> tuple[Part, ...]:
    """Every primitive of the machine, each in the frame of the link it moves with."""
    dims = dims or dimensions(machine)
    rest = kin.link_frames(machine, machine.park())
    roll_link = machine.index("roll") + 1
    centre = rest[machine.n_axes][:3, 3]
    roll_axis = rest[roll_link - 1][:3, 2]
    pitch_axis = rest[roll_link][:3, 2]
    s = dims.beam_section
    parts: list[Part] = []

    def add(link: int, name: str, shape: Shape, size: tuple, at_rest: np.ndarray, color: Rgb):
        """A part given by its pose in the base frame at rest."""
        parts.append(Part(name, link, shape, size, np.linalg.inv(rest[link]) @ at_rest, color))

    def bar(link: int, name: str, start: np.ndarray, end: np.ndarray) -> None:
        length = float(np.linalg.norm(end - start))
        if length > 1e-9:
            add(link, name, "box", (s, s, length), pose_along(start, end), STEEL)

    up = np.array([0.0, 0.0, 1.0])
    origin = np.zeros(3)
    column_centre = np.array([0.0, 0.0, dims.ground_z / 2.0])
    add(
        0,
        "column",
        "cylinder",
        (dims.hub_radius, -dims.ground_z),
        pose_at(column_centre, z_axis=up),
        STEEL,
    )
    add(1, "hub", "cylinder", (dims.hub_radius, 2.0 * s), pose_at(origin, z_axis=up), STEEL)
    # The roll ring hangs in a fork whose bearings sit on the roll axis either side of the gondola:
    # on the CFS the fork ends the arm, on the SDT it stands on the yaw post, d2 above the arm.
    reach = dims.yoke_reach
    tip = np.array([machine.a1, 0.0, 0.0])
    if machine.has_yaw:
        fork_link = machine.index("yaw") + 1
        crossbar = centre - reach * up
        bar(1, "beam", origin, tip)
        bar(fork_link, "post", tip, crossbar)
    else:
        fork_link = 1
        crossbar = centre - reach * tip / machine.a1
        bar(1, "beam", origin, crossbar)
    ring_normal = np.cross(roll_axis, pitch_axis)
    add(
        roll_link,
        "ring",
        "ring",
        (dims.ring_radius, dims.ring_tube),
        pose_at(centre, z_axis=ring_normal),
        RING,
    )
    # The roll axis is the pilot's face-to-back line at rest: the bearings are before and behind.
    for side, sign in (("front", -1.0), ("back", 1.0)):
        bearing = centre + sign * reach * roll_axis
        corner = crossbar + sign * reach * roll_axis
        bar(fork_link, f"fork_{side}", crossbar, corner)
        bar(fork_link, f"arm_{side}", corner, bearing)
        on_ring = centre + sign * (dims.ring_radius - dims.ring_tube) * roll_axis
        size = (1.5 * dims.ring_tube, float(np.linalg.norm(bearing - on_ring)))
        add(roll_link, f"roll_bearing_{side}", "cylinder", size, pose_along(on_ring, bearing), RING)
    return (*parts, *_gondola_parts(machine, dims))


def _gondola_parts(machine: Machine, dims: Dimensions) -> list[Part]:
    """Shell, seat and pilot, written in the pilot frame (the last link's frame)."""
    link = machine.n_axes
    f = pilot_figure(machine)
    u = f.unit
    r_head = dims.head_radius
    hip = 0.32 * u * f.lateral
    shoulders = 1.25 * u
    depth = 0.7 * u
    back_plane = -(0.5 * depth + 0.1 * u) * f.forward

    def box(name: str, centre: np.ndarray, size: tuple[float, float, float], color: Rgb) -> Part:
        # Box axes: x along forward, y lateral, z spine.
        pose = np.eye(4)
        pose[:3, 0], pose[:3, 1], pose[:3, 2] = f.forward, f.lateral, f.spine
        pose[:3, 3] = centre
        return Part(name, link, "box", size, pose, color)

    def limb(name: str, start: np.ndarray, end: np.ndarray, radius: float) -> Part:
        height = float(np.linalg.norm(end - start))
        return Part(name, link, "cylinder", (radius, height), pose_along(start, end), SUIT)

    torso_height = float((f.pelvis - f.neck) @ f.spine)
    seat_pan_centre = f.pelvis + 0.35 * u * f.spine + 0.4 * u * f.forward
    parts = [
        Part(
            "shell",
            link,
            "sphere",
            (dims.gondola_radius,),
            pose_at(f.head),
            SHELL,
            opacity=0.18,
        ),
        box(
            "seat_back",
            (f.neck + f.pelvis) / 2.0 + back_plane - 0.1 * u * f.forward,
            (0.2 * u, 1.5 * u, torso_height + 0.6 * u),
            SEAT,
        ),
        box("seat_pan", seat_pan_centre, (1.9 * u, 1.5 * u, 0.2 * u), SEAT),
        box("torso", (f.neck + f.pelvis) / 2.0, (depth, shoulders, torso_height), SUIT),
        Part("head", link, "sphere", (r_head,), pose_at(f.head), SKIN),
        # The visor shows which way the pilot faces.
        box(
            "visor",
            f.head + 0.75 * r_head * f.forward,
            (0.5 * r_head, 1.2 * r_head, 0.5 * r_head),
            VISOR,
        ),
    ]
    for side, sign in (("left", -1.0), ("right", 1.0)):
        parts.append(limb(f"thigh_{side}", f.pelvis + sign * hip, f.knee + sign * hip, 0.25 * u))
        parts.append(limb(f"shin_{side}", f.knee + sign * hip, f.feet + sign * hip, 0.19 * u))
    return parts
