"""The rim's edges in the image: the search along a normal and the edge residuals' normal
equations, against analytic answers and finite differences (no renderer)."""

from __future__ import annotations

import numpy as np
import pytest

from ipm_eval.perception.rim_edges import (
    EDGES,
    EdgeSamples,
    RimImage,
    edge_normal_equations,
    edge_samples,
    search_edges,
)
from scenes.specs import CartSpec
from sensors.stereo import StereoCamera

#: A camera 3.2 m above the rim, 2.5 m outside the near wall, looking across the cart at 50°.
_C, _S = np.cos(np.radians(50.0)), np.sin(np.radians(50.0))
T_CAM_CART = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, -_S, -_C, 0.0], [0.0, _C, -_S, 0.0], [0.0, 0.0, 0.0, 1.0]]
)
T_CAM_CART[:3, 3] = -T_CAM_CART[:3, :3] @ np.array([0.5, -4.25, 1.85 + 3.2])


def _rig(width: int = 320, height: int = 180) -> StereoCamera:
    return StereoCamera.from_hfov(width, height, np.eye(4))


def _exp(xi: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(xi[3:]).as_matrix()
    T[:3, 3] = xi[:3]
    return T


def test_a_step_is_found_at_its_sub_pixel_place_with_its_polarity() -> None:
    """A vertical step between columns 40 and 41 (at u = 40.5): a sample at u = 37.2 with
    normal +u finds it 3.3 px along, within the parabola's bias on a bilinearly read step
    (0.13 px here); with the opposite polarity there is no edge."""
    grey = np.full((20, 80), 60, dtype=np.uint8)
    grey[:, 41:] = 160
    rig = StereoCamera.from_hfov(80, 20, np.eye(4))
    image = RimImage.from_rig(grey, rig)
    samples = EdgeSamples(
        np.zeros((1, 3)), np.array([[37.2, 9.0]]), np.array([[1.0, 0.0]]), np.zeros(1, np.int64)
    )
    for polarity, expect in ((1.0, True), (0.0, True), (-1.0, False)):
        offset, signed, found = search_edges(
            image, samples, 6, np.full(len(EDGES), polarity), False
        )
        assert bool(found[0]) is expect
        if expect:
            assert offset[0] == pytest.approx(3.3, abs=0.15)
            assert signed[0] == pytest.approx(80.0)  # 60·0.8 + 160·0.2 → 160
    _, _, found = search_edges(image, samples, 3, np.ones(len(EDGES)), True)
    assert not found[0]  # 3.3 px is beyond a 3 px range


def test_normal_equations_recover_a_small_pose_offset() -> None:
    """Edges "found" where the cart at T·exp(ξ0) projects them: one Gauss-Newton step from
    T returns ξ0 to first order (the Jacobian against the exact projection)."""
    cart = CartSpec()
    rig = _rig()
    image = RimImage.from_rig(np.zeros((rig.height, rig.width), np.uint8), rig)
    samples = edge_samples(image, T_CAM_CART, cart)
    assert len(samples.edge) > 60
    assert set(samples.edge.tolist()) == set(range(len(EDGES)))
    xi0 = np.array([0.004, -0.003, 0.002, 0.0004, -0.0003, 0.0005])
    moved = T_CAM_CART @ _exp(xi0)
    X = samples.points_cart @ moved[:3, :3].T + moved[:3, 3]
    fx, fy, cx, cy = image.intrinsics
    uv = np.column_stack([fx * X[:, 0] / X[:, 2] + cx, fy * X[:, 1] / X[:, 2] + cy])
    offset = np.sum((uv - samples.uv) * samples.normal, axis=1)
    eq = edge_normal_equations(
        samples, offset, np.ones(len(offset), bool), T_CAM_CART, image, 50.0, 1e3
    )
    xi = -np.linalg.solve(eq.H, eq.g)
    np.testing.assert_allclose(xi, xi0, rtol=0.02, atol=2e-5)


def test_samples_have_outward_unit_normals_in_the_image() -> None:
    cart = CartSpec()
    rig = _rig()
    image = RimImage.from_rig(np.zeros((rig.height, rig.width), np.uint8), rig)
    s = edge_samples(image, T_CAM_CART, cart)
    np.testing.assert_allclose(np.linalg.norm(s.normal, axis=1), 1.0, atol=1e-12)
    # The outward normal points away from the projected cart centre at rim height.
    centre = T_CAM_CART[:3, :3] @ np.array([0.0, 0.0, cart.rim_z_m]) + T_CAM_CART[:3, 3]
    fx, fy, cx, cy = image.intrinsics
    c_uv = np.array([fx * centre[0] / centre[2] + cx, fy * centre[1] / centre[2] + cy])
    assert np.all(np.sum((s.uv - c_uv) * s.normal, axis=1) > 0.0)


def test_bad_input_is_one_clear_error() -> None:
    rig = _rig()
    with pytest.raises(ValueError, match="left_grey must be an"):
        RimImage.from_rig(np.zeros((rig.height, rig.width), np.float32), rig)
    with pytest.raises(ValueError, match="left_grey must be 180"):
        RimImage.from_rig(np.zeros((10, 10), np.uint8), rig)
    with pytest.raises(ValueError, match="stereo must be"):
        RimImage.from_rig(np.zeros((10, 10), np.uint8), None)  # type: ignore[arg-type]
