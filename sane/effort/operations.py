"""The annotation tool's own box edits, in numpy, exactly as the browser applies them.

Mirrors static/annotate/actions.js (key nudges: move 5 cm in the box's frame, turn 1°, resize
5 cm about the centre, sizes never below 0.1 m) and static/annotate/interact.js (drags: move the
box, turn it by the round handle 0.8 m ahead of its front face, move edges or a corner with the
opposite edges staying put, draw an axis-aligned rectangle in the bird's-eye view), so a simulated
edit lands where the real tool would put it.
"""

from __future__ import annotations

import numpy as np

from sane.boxes import wrap_yaw

STEP = 0.05  # metres per key press (actions.js STEP)
TURN = np.pi / 180.0  # radians per key press (actions.js TURN)
MIN_SIDE = 0.1  # metres (interact.js MIN_SIDE, actions.js resize floor)
HANDLE_REACH = 0.8  # metres ahead of the front face (common/geometry.js HANDLE_REACH)
DRAWN_HEIGHT = 1.6  # a drawn box before the tool fits its height (interact.js drawnBox)

EDGES = ("x+", "x-", "y+", "y-")
CORNERS = ("x+y+", "x+y-", "x-y+", "x-y-")


def _box(box) -> np.ndarray:
    return np.asarray(box, dtype=np.float64).reshape(7).copy()


def from_box(box: np.ndarray, lx: float, ly: float, lz: float = 0.0) -> np.ndarray:
    """A point given in the box's frame (x along the heading, y to its left), in the LiDAR frame."""
    c, s = np.cos(box[6]), np.sin(box[6])
    return np.array([box[0] + c * lx - s * ly, box[1] + s * lx + c * ly, box[2] + lz])


def to_box(box: np.ndarray, x: float, y: float) -> np.ndarray:
    """A bird's-eye point in the box's frame."""
    c, s = np.cos(box[6]), np.sin(box[6])
    dx, dy = x - box[0], y - box[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy])


def key_move(box, dx: int = 0, dy: int = 0, dz: int = 0) -> np.ndarray:
    """W/S (dx), A/D (dy), R/F (dz): one press moves STEP along the box's own axes."""
    out = _box(box)
    out[:3] = from_box(out, dx * STEP, dy * STEP, dz * STEP)
    return out


def key_turn(box, turns: int) -> np.ndarray:
    """Q/E: TURN per press, left for positive turns."""
    out = _box(box)
    out[6] = wrap_yaw(out[6] + turns * TURN)
    return out


def key_resize(box, axis: int, sign: int) -> np.ndarray:
    """Shift+W/S (length), Shift+D/A (width), Shift+R/F (height): STEP about the centre."""
    out = _box(box)
    out[3 + axis] = max(MIN_SIDE, out[3 + axis] + sign * STEP)
    return out


def drag_move(box, x: float, y: float) -> np.ndarray:
    """Drag the box inside its footprint: the centre goes where the drag takes it."""
    out = _box(box)
    out[0], out[1] = x, y
    return out


def drag_rotate(box, yaw: float) -> np.ndarray:
    """Drag the round handle: the box turns about its centre to the handle's new bearing."""
    out = _box(box)
    out[6] = wrap_yaw(yaw)
    return out


def drag_edges(box, mode: str, dx: float = 0.0, dy: float = 0.0) -> np.ndarray:
    """Drag an edge ("x+", "y-") or a corner ("x+y-") by (dx, dy) in the box's frame.

    interact.js ``resize``: each grabbed edge moves by the drag along its axis, the opposite edge
    stays where it was, and a side never shrinks below MIN_SIDE.
    """
    out = _box(box)
    shift = np.zeros(2)
    for part in (mode[i:i + 2] for i in range(0, len(mode), 2)):
        axis = 0 if part[0] == "x" else 1
        sign = 1.0 if part[1] == "+" else -1.0
        size = out[3 + axis]
        new = max(MIN_SIDE, size + sign * (dx if axis == 0 else dy))
        shift[axis] = sign * (new - size) / 2.0
        out[3 + axis] = new
    out[:2] = from_box(box, shift[0], shift[1])[:2]
    return out


def draw_rectangle(x0: float, y0: float, x1: float, y1: float, z: float, h: float) -> np.ndarray:
    """Draw mode: the box spanned by a drag from (x0, y0) to (x1, y1) (interact.js drawnBox).

    The long side becomes the length; yaw is 0 when the rectangle is wider in x, else pi/2. The
    tool then takes the height from the points under the footprint (tools.js createDrawn); the
    caller passes that height and centre z. No side is below MIN_SIDE: the tool makes none smaller
    (and the server refuses a box under 0.05 m), so a slip of the hand on a thin object still gives
    a box the annotator then widens.
    """
    dx, dy = max(abs(x1 - x0), MIN_SIDE), max(abs(y1 - y0), MIN_SIDE)
    yaw = 0.0 if dx >= dy else float(wrap_yaw(np.pi / 2))
    return np.array([(x0 + x1) / 2, (y0 + y1) / 2, z, max(dx, dy), min(dx, dy), h, yaw])


def handle_radius(box) -> float:
    """Distance of the heading handle from the box centre."""
    return float(box[3] / 2.0 + HANDLE_REACH)
