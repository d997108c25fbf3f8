"""The measured contact force as an arrow in the 3D view.

The geometry is made once (a unit shaft and a cone, along +z) and every
update only moves, turns and stretches it. Rebuilding an arrow's geometry
at 30 Hz (viser's ``add_arrows`` points) kept software-rendered browsers
busy enough to delay every button's answer by about 200 ms.
"""
from __future__ import annotations

import numpy as np

SEGMENTS = 16


def _ring(radius_m: float, z_m: float) -> np.ndarray:
    angles = np.linspace(0.0, 2.0 * np.pi, SEGMENTS, endpoint=False)
    return np.column_stack([radius_m * np.cos(angles), radius_m * np.sin(angles), np.full(SEGMENTS, z_m)])


def shaft_mesh(radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed cylinder from z = 0 to z = 1 (vertices in m, triangle faces)."""
    vertices = np.vstack([_ring(radius_m, 0.0), _ring(radius_m, 1.0), [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]])
    i = np.arange(SEGMENTS)
    j = (i + 1) % SEGMENTS
    bottom, top = 2 * SEGMENTS, 2 * SEGMENTS + 1
    sides = np.vstack([np.column_stack([i, j, j + SEGMENTS]), np.column_stack([i, j + SEGMENTS, i + SEGMENTS])])
    caps = np.vstack([np.column_stack([np.full(SEGMENTS, bottom), j, i]),
                      np.column_stack([np.full(SEGMENTS, top), i + SEGMENTS, j + SEGMENTS])])
    return vertices.astype(np.float32), np.vstack([sides, caps]).astype(np.uint32)


def cone_mesh(radius_m: float, length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A cone with its base at z = 0 and its tip at z = ``length_m``."""
    vertices = np.vstack([_ring(radius_m, 0.0), [[0.0, 0.0, length_m], [0.0, 0.0, 0.0]]])
    i = np.arange(SEGMENTS)
    j = (i + 1) % SEGMENTS
    tip, base = SEGMENTS, SEGMENTS + 1
    faces = np.vstack([np.column_stack([i, j, np.full(SEGMENTS, tip)]), np.column_stack([np.full(SEGMENTS, base), j, i])])
    return vertices.astype(np.float32), faces.astype(np.uint32)


def rotation_z_to(direction: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) turning +z onto ``direction`` (any non-zero length)."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    w = 1.0 + d[2]
    if w < 1e-9:  # straight down: half a turn about x
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([w, -d[1], d[0], 0.0])  # (1 + z.d, z x d)
    return q / np.linalg.norm(q)


class ForceArrow:
    """An arrow from a point along a force, ``m_per_n`` metres long per newton."""

    def __init__(self, scene, name: str, m_per_n: float, color=(230, 40, 40), shaft_radius_m: float = 0.006,
                 head_radius_m: float = 0.014, head_length_m: float = 0.03):
        self.m_per_n = m_per_n
        self.head_length_m = head_length_m
        self.root = scene.add_frame(name, show_axes=False, visible=False)
        vertices, faces = shaft_mesh(shaft_radius_m)
        self.shaft = scene.add_mesh_simple(f"{name}/shaft", vertices, faces, color=color, cast_shadow=False)
        vertices, faces = cone_mesh(head_radius_m, head_length_m)
        self.head = scene.add_mesh_simple(f"{name}/head", vertices, faces, color=color, cast_shadow=False)

    @property
    def visible(self) -> bool:
        return self.root.visible

    def show(self, origin_m: np.ndarray, force_n: np.ndarray) -> None:
        """Point the arrow from ``origin_m`` along ``force_n`` (base frame, N)."""
        length = self.m_per_n * float(np.linalg.norm(force_n))
        shaft = max(length - self.head_length_m, 1e-4)
        self.root.position = np.asarray(origin_m, dtype=float)
        self.root.wxyz = rotation_z_to(force_n)
        self.shaft.scale = (1.0, 1.0, shaft)
        self.head.position = (0.0, 0.0, shaft)
        self.root.visible = True

    def hide(self) -> None:
        self.root.visible = False
