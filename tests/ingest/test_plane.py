"""Motion plane: PCA plane, axes conventions, sign towards the target, out-of-plane RMS."""

from __future__ import annotations

import numpy as np

from mocapwhip.ingest.plane import estimate_plane


def _planar_whip(rng: np.random.Generator, heading: float, tilt_noise: float = 0.0,
                 n: int = 400, links: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Whip markers moving in the vertical plane along horizontal direction ``heading`` (rad)."""
    u = np.array([np.cos(heading), np.sin(heading), 0.0])
    t = np.linspace(0, 2, n)
    pts = np.empty((n, links, 3))
    for k in range(links):
        s = 0.3 * (k + 1) * np.sin(2 * np.pi * 0.7 * t + 0.3 * k) + 0.05 * k
        h = 1.5 - 0.2 * k + 0.3 * np.cos(2 * np.pi * 0.5 * t + k)
        pts[:, k] = np.array([2.0, -1.0, 0.0]) + s[:, None] * u + h[:, None] * [0, 0, 1]
    pts += rng.normal(0, tilt_noise, pts.shape)
    return pts, u


def test_vertical_plane_axes_and_target_sign(rng: np.random.Generator) -> None:
    pts, u = _planar_whip(rng, heading=0.6, tilt_noise=0.002)
    target = np.broadcast_to(np.array([2.0, -1.0, 1.0]) - 3.0 * u, (pts.shape[0], 1, 3))
    allp = np.concatenate([pts, target], axis=1)
    names = [f"W{k}" for k in range(1, 6)] + ["target"]
    roles = {f"link_{k}": f"W{k}" for k in range(1, 6)} | {"target": "target"}
    plane, info = estimate_plane(allp, names, roles)
    np.testing.assert_allclose(plane.z_axis, [0, 0, 1], atol=1e-2)
    np.testing.assert_allclose(plane.x_axis, -u, atol=1e-2)  # towards the target
    assert abs(plane.x_axis[2]) < 1e-12  # horizontal by construction
    assert info["x_sign_from"] == "target"
    assert 0.0015 < plane.out_of_plane_rms_m < 0.0025  # the 2 mm noise, normal component
    xz = plane.to_plane(allp[:, -1])
    assert np.all(xz[:, 0] > 2.0)


def test_sign_from_tip_excursion(rng: np.random.Generator) -> None:
    pts, u = _planar_whip(rng, heading=-2.0)
    # a crack: the tip shoots far along +u once
    pts[200:205, -1] += 4.0 * u
    names = [f"W{k}" for k in range(1, 6)]
    plane, info = estimate_plane(pts, names, {f"link_{k}": f"W{k}" for k in range(1, 6)})
    assert info["x_sign_from"] == "tip excursion"
    assert plane.x_axis @ u > 0.99
    assert plane.out_of_plane_rms_m < 1e-9  # exactly planar


def test_falls_back_to_moving_markers(rng: np.random.Generator) -> None:
    pts, u = _planar_whip(rng, heading=1.0, links=3)
    still = np.broadcast_to(np.array([9.0, 9.0, 0.0]), (pts.shape[0], 1, 3))
    plane, info = estimate_plane(np.concatenate([pts, still], 1), ["a", "b", "c", "d"], {})
    assert info["points_from"] == "moving markers" and info["markers_used"] == ["a", "b", "c"]
    assert abs(abs(plane.x_axis @ u) - 1) < 1e-9


def test_origin_is_handle_at_rest(rng: np.random.Generator) -> None:
    pts, u = _planar_whip(rng, heading=0.3, links=4)
    handle = pts[:, :1].copy()
    handle[:30] = [1.0, 2.0, 1.2]  # holds still first
    allp = np.concatenate([handle, pts], axis=1)
    names = ["handle", "W1", "W2", "W3", "W4"]
    roles = {"handle": "handle"} | {f"link_{k}": f"W{k}" for k in range(1, 5)}
    plane, info = estimate_plane(allp, names, roles)
    np.testing.assert_allclose(plane.origin, [1.0, 2.0, 1.2])
    np.testing.assert_allclose(plane.to_plane(handle[:30]), 0.0, atol=1e-12)
