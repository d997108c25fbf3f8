"""The force arrow's geometry and pose: tip at origin + m_per_n * force, for any direction."""
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ui.force_arrow import ForceArrow, cone_mesh, rotation_z_to, shaft_mesh


class RecordingScene:
    """Scene nodes as plain attribute holders (what the arrow sets is what a viser handle receives)."""

    def add_frame(self, name, show_axes=True, visible=True):
        return SimpleNamespace(name=name, visible=visible, position=np.zeros(3), wxyz=np.array([1.0, 0, 0, 0]))

    def add_mesh_simple(self, name, vertices, faces, **_kw):
        return SimpleNamespace(name=name, vertices=vertices, faces=faces, position=(0.0, 0.0, 0.0), scale=1.0)


def apply(wxyz, v):
    w, x, y, z = wxyz
    return Rotation.from_quat([x, y, z, w]).apply(v)


@pytest.mark.parametrize("direction", [(0, 0, 1), (0, 0, -1), (1, 0, 0), (0, -3, 0), (1, 2, -0.5), (1e-3, 0, -1)])
def test_rotation_turns_z_onto_the_direction(direction):
    d = np.asarray(direction, dtype=float)
    q = rotation_z_to(d)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    np.testing.assert_allclose(apply(q, [0.0, 0.0, 1.0]), d / np.linalg.norm(d), atol=1e-9)


def test_meshes_are_closed_and_indexed_in_range():
    for vertices, faces in (shaft_mesh(0.006), cone_mesh(0.014, 0.03)):
        assert faces.max() < len(vertices) and faces.min() >= 0
        edges = np.sort(np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        assert np.all(counts == 2)  # every edge shared by two triangles: a closed surface
    vertices, _ = shaft_mesh(0.006)
    assert vertices[:, 2].min() == 0.0 and vertices[:, 2].max() == 1.0


def test_the_tip_lies_at_the_origin_plus_the_scaled_force():
    arrow = ForceArrow(RecordingScene(), "/force", m_per_n=0.01)
    origin, force = np.array([0.5, -0.1, 0.3]), np.array([3.0, -4.0, -12.0])
    arrow.show(origin, force)
    assert arrow.visible
    shaft_z = arrow.shaft.scale[2]
    tip_local = np.array(arrow.head.position) + [0.0, 0.0, arrow.head_length_m]
    assert shaft_z == pytest.approx(0.01 * 13.0 - 0.03)
    np.testing.assert_allclose(arrow.root.position + apply(arrow.root.wxyz, tip_local), origin + 0.01 * force, atol=1e-9)
    arrow.hide()
    assert not arrow.visible
