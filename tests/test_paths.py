import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import fresnel

from jaxtruck import sim as P


def test_arc_and_straight_geometry():
    R = 35.0
    p = P.Path.from_segments([P.straight(30.0), P.arc(50.0, R)], start=(-5.0, 1.0), heading=0.0)
    th = 50.0 / R
    np.testing.assert_allclose([p.x[-1], p.y[-1]], [25 + R * np.sin(th), 1 + R * (1 - np.cos(th))],
                               atol=1e-9)
    np.testing.assert_allclose(p.heading[-1], th, atol=1e-12)
    np.testing.assert_allclose(p.length, 80.0)
    assert float(p.curvature_at(10.0)) == 0 and abs(float(p.curvature_at(60.0)) - 1 / R) < 1e-12


def test_clothoid_matches_fresnel_integrals():
    L, k1 = 200.0, 1 / 35.0
    p = P.Path.from_segments([P.clothoid(L, 0.0, k1)])
    # heading = a s^2 with a = k1 / (2 L); x + i y = int exp(i a s^2) ds
    a = k1 / (2 * L)
    S, C = fresnel(L * np.sqrt(2 * a / np.pi))
    scale = np.sqrt(np.pi / (2 * a))
    np.testing.assert_allclose([p.x[-1], p.y[-1]], [scale * C, scale * S], atol=1e-6)
    np.testing.assert_allclose(p.heading[-1], a * L**2, atol=1e-12)


def test_lane_change_is_smooth_and_returns_to_the_heading():
    p = P.Path.from_segments([P.straight(10.0), P.lane_change(90.0, 3.5), P.straight(10.0)])
    np.testing.assert_allclose(p.heading[-1], 0.0, atol=1e-12)
    assert abs(float(p.y[-1]) - 3.5) < 0.01  # the exact shift (small-angle formula: 3.5)
    k = np.asarray(p.curvature)
    assert np.abs(np.diff(k)).max() < 1e-3  # continuous curvature
    assert abs(k[0]) < 1e-12 and abs(k[-1]) < 1e-12


def test_projection_recovers_arc_length_and_offset_and_is_differentiable():
    p = P.Path.from_segments([P.straight(20.0), P.clothoid(100.0, 0.0, 0.02), P.arc(40.0, 50.0)])
    for s0, d in ((5.0, 0.7), (60.0, -1.2), (130.0, 1.5)):
        x0, y0 = p.position(s0)
        th = p.heading_at(s0)
        px, py = x0 - d * jnp.sin(th), y0 + d * jnp.cos(th)
        s, off = p.project(px, py)
        np.testing.assert_allclose([s, off], [s0, d], atol=2e-3)
        # d(offset)/d(point) is the unit normal, d(s)/d(point) the tangent / (1 - kappa d)
        J = jax.jacfwd(lambda q: jnp.stack(p.project(q[0], q[1])))(jnp.stack([px, py]))
        k = float(p.curvature_at(s0))
        # (exact up to the linear interpolation between grid points: DS * kappa = 5e-3)
        np.testing.assert_allclose(J[1], [-np.sin(th), np.cos(th)], atol=5e-3)
        np.testing.assert_allclose(J[0], np.array([np.cos(th), np.sin(th)]) / (1 - k * d),
                                   atol=5e-3)
    # jit and vmap: no Python control flow on the query point
    pts = jnp.array([[5.0, 0.1], [50.0, 3.0], [100.0, 20.0]])
    s_v, _ = jax.jit(jax.vmap(p.project))(pts[:, 0], pts[:, 1])
    s_l = [float(p.project(*q)[0]) for q in pts]
    np.testing.assert_allclose(s_v, s_l, rtol=1e-12)


def test_speed_profile_and_bad_segments():
    v = P.SpeedProfile(s=jnp.array([0.0, 100.0, 250.0]), v=jnp.array([18.0, 18.0, 24.0]))
    np.testing.assert_allclose([v(50.0), v(175.0), v(400.0)], [18.0, 21.0, 24.0])
    with pytest.raises(ValueError, match="length"):
        P.straight(0.0)
    with pytest.raises(ValueError, match="radius"):
        P.arc(10.0, 0.0)
