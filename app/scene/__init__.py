"""The live 3D view of the machine (viser), served through the console's port by app.view_proxy.

Conventions (as core.kinematics and README "Conventions"):
- Base frame: z up along the main axis, x along the arm at q = 0; viser's up direction is +z.
- The node tree follows the DH chain: `/machine` is the base, then one frame node per link,
  each the child of the previous (CFS `/machine/arm/roll/pitch`, SDT `/machine/arm/yaw/roll/pitch`).
  A node's pose is its local transform, the DH link A_i = Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha),
  so composing the chain gives `core.kinematics.link_frames`.
- viser stores a pose as `wxyz` (unit quaternion, scalar first) and `position` (m): the rotation
  and translation of p_parent = R p_local + t.
- The last link frame is the pilot frame: x face to back (the face looks along -x), y left to
  right, z head to pelvis. The gondola, seat and pilot figure are drawn in it.
- The felt G arrow is in the pilot frame, along (Gx, Gy, Gz), its tip at the top of the pilot's
  head, `Dimensions.arrow_m_per_g` metres per G long (the machine's max_g fills 80 % of the
  gondola radius: 0.12 m/G on the CFS preset, 0.40 m/G on the SDT). Colour by |G|: green below
  4 G, yellow below 7 G, red above (`nodes.G_LEVELS`).
- The trail is the head's path in the base frame over the last `trail_s` seconds.
"""

from app.scene.layout import Dimensions, Part, dimensions, machine_parts
from app.scene.nodes import G_LEVELS, MachineScene, g_color
from app.scene.timeline import Timeline
from app.scene.view import SceneView, ViewMode

__all__ = [
    "G_LEVELS",
    "Dimensions",
    "MachineScene",
    "Part",
    "SceneView",
    "Timeline",
    "ViewMode",
    "dimensions",
    "g_color",
    "machine_parts",
]
