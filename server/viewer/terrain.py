"""The terrain drawn under a clip: its boxes (and the ground grid), and the terrain of an interpolated gait."""

from __future__ import annotations

from typing import Any

import numpy as np
from gaitlib.generator.simulate import terrain_boxes
from gaitlib.generator.terrain import terrain_from_dict

__all__ = ["TERRAIN_MARGIN", "TERRAIN_WIDTH", "TREAD_COLORS", "add_terrain", "blend_terrain", "clip_x_span",
           "terrain_box_specs"]

TERRAIN_WIDTH = 0.6  # m, lateral (y) extent of the terrain boxes
TERRAIN_MARGIN = 1.5  # m of ground shown before and after the strides played
TREAD_COLORS = ((176, 176, 176), (150, 150, 150))  # alternate boxes (treads, piles)


def blend_terrain(source_terrain: dict[str, Any], point: dict[str, float]) -> dict[str, Any]:
    """The terrain of an interpolated gait: a corner gait's terrain with the query point's
    terrain parameters (axes named like terrain fields, e.g. ``rise``) put in.  Falls back
    to the corner's terrain if the result is not a valid terrain."""
    out = dict(source_terrain)
    for k, v in point.items():
        if k in out and k != "kind":
            out[k] = float(v)
    try:
        terrain_from_dict(out)
    except ValueError:
        return dict(source_terrain)
    return out



def terrain_box_specs(terrain: dict[str, Any], x_lo: float, x_hi: float, width: float = TERRAIN_WIDTH,
                      margin: float = TERRAIN_MARGIN) -> list[tuple[np.ndarray, np.ndarray]]:
    """Boxes ``(center (3,), dimensions (3,))`` that draw ``terrain`` over ``[x_lo, x_hi]``.

    The boxes come from ``generator.simulate.terrain_boxes`` (the same boxes the checker
    simulates on) clipped to ``[x_lo - margin, x_hi + margin]`` in x (the flat ground is a
    2 km slab otherwise), ``width`` wide in y, centred on y = 0.
    """
    boxes = terrain_boxes(terrain_from_dict(terrain), x_lo, x_hi)
    lo, hi = x_lo - margin, x_hi + margin
    out = []
    for x0, x1, z_top, z_bottom in boxes:
        a, b = max(x0, lo), min(x1, hi)
        if b - a <= 1e-9 or z_top - z_bottom <= 1e-9:
            continue
        center = np.array([(a + b) / 2, 0.0, (z_top + z_bottom) / 2])
        out.append((center, np.array([b - a, width, z_top - z_bottom])))
    return out




def clip_x_span(clip: Any, strides: int) -> tuple[float, float]:
    """The x range the robot's base covers over ``strides`` strides of ``clip``, with 0.3 m either side."""
    bx = clip.trajectory.q[:, clip.trajectory.q_names.index("base_x")]
    return float(bx.min()) - 0.3, float(bx.max()) + (strides - 1) * float(clip.stride[0]) + 0.3


def add_terrain(scene: Any, clip: Any, strides: int) -> list[Any]:
    """The ground grid and the terrain boxes under ``strides`` strides of ``clip`` (a playback Clip) in
    ``scene`` (a client's or a server's); their handles.  ValueError if the terrain cannot be drawn."""
    from gaitlib.server.viewer.scene import add_ground_grid

    x_lo, x_hi = clip_x_span(clip, strides)
    specs = terrain_box_specs(clip.terrain, x_lo, x_hi)
    handles = add_ground_grid(scene, x_lo, x_hi)
    for i, (center, dims) in enumerate(specs):
        handles.append(scene.add_box(f"/terrain/box_{i}", color=TREAD_COLORS[i % 2], dimensions=tuple(dims),
                                     position=tuple(center), cast_shadow=False))
    return handles
