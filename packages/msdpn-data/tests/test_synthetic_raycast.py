"""Ray casting against the synthetic primitives: hand-computed hits, and the camera caster
(screen-space culling, axis-aligned fast path) against the brute-force caster."""

from __future__ import annotations

import numpy as np
import pytest
from msdpn_core.camera import PinholeCamera
from msdpn_data.synthetic.builder import SceneBuilder
from msdpn_data.synthetic.generate import SequenceRenderer, SynthConfig, plan_sequences
from msdpn_data.synthetic.raycast import cast_camera, cast_rays, surface_at
from msdpn_data.synthetic.shading import Lighting


def _geometry(boxes=(), cylinders=()):  # noqa: ANN001, ANN202
    b = SceneBuilder(np.random.default_rng(0))
    m = b.material("wall")
    for center, size, yaw in boxes:
        b.oriented_box(np.array(center[:2]), center[2] - size[2] / 2, center[2] + size[2] / 2,
                       np.array(size[:2]), yaw, m)
    for xy, z0, z1, r in cylinders:
        b.cylinder(np.array(xy), z0, z1, r, m)
    light = Lighting(0.3, np.zeros((0, 3)), np.zeros(0), np.zeros(0, int), np.zeros(3), 0.0, np.zeros((2, 3)))
    return b.build("t", "indoor", light, []).geometry


def test_box_hits_match_hand_computation() -> None:
    g = _geometry(boxes=[((5.0, 0.0, 0.0), (1.0, 1.0, 1.0), 0.0), ((0.0, 6.0, 0.0), (1.0, 1.0, 1.0), np.pi / 4)])
    dirs = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.2]])
    t, prim = cast_rays(g, np.zeros(3), dirs)
    assert t[0] == pytest.approx(4.5)
    assert prim[0] == 0
    # The yawed box shows its vertical edge to the ray: 6 - sqrt(2)/2.
    assert t[1] == pytest.approx(6 - np.sqrt(0.5))
    assert prim[1] == 1
    assert np.isinf(t[2]) and prim[2] == -1
    # Rising 0.2 m per metre, the ray is at z = 0.9 at the near face, above the top (0.5).
    assert np.isinf(t[3])


def test_ray_starting_inside_a_box_ignores_it() -> None:
    g = _geometry(boxes=[((0.0, 0.0, 0.0), (4.0, 4.0, 4.0), 0.0), ((5.0, 0.0, 0.0), (1.0, 1.0, 1.0), 0.0)])
    t, prim = cast_rays(g, np.zeros(3), np.array([[1.0, 0.0, 0.0]]))
    assert t[0] == pytest.approx(4.5) and prim[0] == 1


def test_cylinder_side_and_cap() -> None:
    g = _geometry(cylinders=[((4.0, 0.0), 0.0, 2.0, 1.0)])
    t, prim = cast_rays(g, np.array([0.0, 0.0, 1.0]), np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 1.0]]))
    assert t[0] == pytest.approx(3.0) and prim[0] == 0
    assert np.isinf(t[1])
    t, _ = cast_rays(g, np.array([4.2, 0.0, 5.0]), np.array([[0.0, 0.0, -1.0]]))
    assert t[0] == pytest.approx(3.0)  # the top cap at z = 2
    s = surface_at(g, np.array([[4.2, 0.0, 2.0], [3.0, 0.0, 1.0]]), np.array([0, 0]))
    np.testing.assert_allclose(s.normal, [[0, 0, 1], [-1, 0, 0]], atol=1e-6)


@pytest.mark.parametrize("family", ["indoor", "street"])
def test_camera_caster_equals_brute_force(family: str) -> None:
    """Culling to screen rectangles and the axis-aligned fast path change nothing."""
    cfg = SynthConfig(family=family, frames=40, test_frames=0, width=64, height=48)
    plan = plan_sequences(cfg)[0]
    r = SequenceRenderer(cfg, plan)
    camera = PinholeCamera(fx=60, fy=60, cx=31.5, cy=23.5, width=64, height=48)
    for i in (0, plan.n_frames - 1):
        pose = r.laser_pose(i) @ r.camera_to_laser
        depth, prim, dirs = cast_camera(r.scene.geometry, camera, pose.rotation, pose.translation)
        t, p = cast_rays(r.scene.geometry, pose.translation, dirs.reshape(-1, 3).astype(np.float64))
        np.testing.assert_allclose(depth.reshape(-1), t, rtol=1e-4)
        assert np.mean(prim.reshape(-1) == p) > 0.99  # ties between touching faces may differ
        hit = np.isfinite(depth).reshape(-1)
        points = pose.translation + t[hit, None] * dirs.reshape(-1, 3)[hit]
        s = surface_at(r.scene.geometry, points, p[hit])
        # Every visible face faces the camera.
        assert np.all(np.einsum("ij,ij->i", s.normal, dirs.reshape(-1, 3)[hit]) < 1e-4)
