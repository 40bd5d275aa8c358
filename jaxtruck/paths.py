"""Reference paths parametrised by arc length: straight, arc, clothoid, lane change, and their
concatenation; differentiable nearest-point and look-ahead queries.

A path is built on the host from segments, each a curvature profile kappa(s) [1/m] over its
length [m]; heading and position are integrated on a fine grid (`ds` = 0.25 m, heading by the
exact integral of the linear-in-s curvature between grid points, position by Simpson's rule:
position error below 1e-6 m over 500 m), and stored as arrays. Queries interpolate linearly
between grid points, so they are differentiable in the query point (`jnp.interp`), with no
Python control flow on traced values.

The nearest point of a query point P is found by a coarse search over every 20th grid point
(5 m), a fine search in a fixed window of +-10 m around the best coarse point, and a projection
onto the tangent there; the arc length found is differentiable in P (the discrete searches have
zero derivative, the projection carries it). Paths must not come back within about 5 m of
themselves (none of the scenarios' do).

The path is the centre line of the lane: lane edges lie `lane_width / 2` [m] (default 3.5 m
lane) to each side, following the path through lane changes.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np


DS = 0.25  # grid spacing [m]
_COARSE = 20  # coarse search every 20 grid points (5 m)
_WINDOW = 2 * _COARSE  # fine window half-width in grid points (10 m)


class Segment(eqx.Module):
    """A path segment: `length` [m] and curvature at its start and end [1/m] (linear between),
    plus an optional sinusoidal part `amp * sin(2 pi s / length)` [1/m] for lane changes."""

    length: float = eqx.field(static=True)
    k0: float = eqx.field(static=True, default=0.0)
    k1: float = eqx.field(static=True, default=0.0)
    amp: float = eqx.field(static=True, default=0.0)

    def __check_init__(self):
        if not self.length > 0:
            raise ValueError(f"segment length = {self.length} [m] must be > 0")

    def curvature(self, s):
        s = np.asarray(s)
        return (self.k0 + (self.k1 - self.k0) * s / self.length
                + self.amp * np.sin(2 * np.pi * s / self.length))


def straight(length: float) -> Segment:
    """A straight line of `length` [m]."""
    return Segment(length)


def arc(length: float, radius: float) -> Segment:
    """A circular arc of `length` [m] and signed `radius` [m] (> 0 turns left)."""
    if radius == 0:
        raise ValueError("arc radius [m] must be non-zero")
    return Segment(length, 1.0 / radius, 1.0 / radius)


def clothoid(length: float, k0: float, k1: float) -> Segment:
    """A clothoid: curvature linear in arc length from `k0` to `k1` [1/m] over `length` [m]."""
    return Segment(length, k0, k1)


def lane_change(length: float, offset: float) -> Segment:
    """A smooth lane change: lateral shift `offset` [m] (> 0 to the left) over `length` [m],
    heading back to the start heading at the end. Curvature A sin(2 pi s / L) with
    A = 2 pi offset / L^2: zero curvature and heading at both ends, continuous everywhere
    (the small-angle shift is A L^2 / (2 pi); the exact shift is integrated and reported by
    `Path.position`)."""
    return Segment(length, amp=2 * math.pi * offset / length**2)


class Path(eqx.Module):
    """A reference path on a fine arc-length grid. Arrays over the grid: `s` [m], `x`, `y` [m],
    `heading` [rad], `curvature` [1/m]; `lane_width` [m]."""

    s: jax.Array
    x: jax.Array
    y: jax.Array
    heading: jax.Array
    curvature: jax.Array
    lane_width: float = eqx.field(static=True, default=3.5)

    @classmethod
    def from_segments(cls, segments, *, start=(0.0, 0.0), heading=0.0, lane_width=3.5):
        """Concatenate `segments` starting at `start` [m] with `heading` [rad]."""
        s_cells, k0, km, k1 = [], [], [], []
        s0 = 0.0
        for seg in segments:
            n = max(int(round(seg.length / DS)), 1)
            edges = np.linspace(0.0, seg.length, n + 1)
            s_cells.append(s0 + edges[:-1])
            k0.append(seg.curvature(edges[:-1]))
            km.append(seg.curvature(0.5 * (edges[:-1] + edges[1:])))
            k1.append(seg.curvature(edges[1:]))
            s0 += seg.length
        s_start, k0, km, k1 = (np.concatenate(v) for v in (s_cells, k0, km, k1))
        h = np.diff(np.concatenate([s_start, [s0]]))
        # heading: exact integral of the quadratic through (k0, km, k1) over each cell
        # (Simpson), and over its first half for the cell's mid point
        th = heading + np.concatenate([[0.0], np.cumsum(h / 6 * (k0 + 4 * km + k1))])
        th_mid = th[:-1] + h / 24 * (5 * k0 + 8 * km - k1)
        # position: Simpson on (cos, sin) of the heading
        cx = h / 6 * (np.cos(th[:-1]) + 4 * np.cos(th_mid) + np.cos(th[1:]))
        cy = h / 6 * (np.sin(th[:-1]) + 4 * np.sin(th_mid) + np.sin(th[1:]))
        x = start[0] + np.concatenate([[0.0], np.cumsum(cx)])
        y = start[1] + np.concatenate([[0.0], np.cumsum(cy)])
        s = np.concatenate([s_start, [s0]])
        kappa = np.concatenate([k0, k1[-1:]])
        return cls(s=jnp.asarray(s), x=jnp.asarray(x), y=jnp.asarray(y), heading=jnp.asarray(th),
                   curvature=jnp.asarray(kappa), lane_width=lane_width)

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def position(self, s):
        """(x, y) [m] at arc length `s` [m] (clamped to the path)."""
        return jnp.interp(s, self.s, self.x), jnp.interp(s, self.s, self.y)

    def heading_at(self, s):
        """Heading [rad] at arc length `s`."""
        return jnp.interp(s, self.s, self.heading)

    def curvature_at(self, s):
        """Curvature [1/m] at arc length `s`."""
        return jnp.interp(s, self.s, self.curvature)

    def project(self, px, py):
        """(arc length [m], signed lateral offset [m], > 0 left of the path) of the nearest
        path point to (px, py). Differentiable in (px, py)."""
        xs, ys = self.x, self.y
        n = xs.shape[0]
        coarse = jnp.argmin((xs[::_COARSE] - px) ** 2 + (ys[::_COARSE] - py) ** 2) * _COARSE
        lo = jnp.clip(coarse - _WINDOW, 0, max(n - 2 * _WINDOW - 1, 0))
        wx = jax.lax.dynamic_slice_in_dim(xs, lo, min(2 * _WINDOW + 1, n))
        wy = jax.lax.dynamic_slice_in_dim(ys, lo, min(2 * _WINDOW + 1, n))
        i = lo + jnp.argmin((wx - px) ** 2 + (wy - py) ** 2)
        i = jax.lax.stop_gradient(i)
        th = self.heading[i]
        c, s_ = jnp.cos(th), jnp.sin(th)
        dx, dy = px - xs[i], py - ys[i]
        along = dx * c + dy * s_
        s = jnp.clip(self.s[i] + along, self.s[0], self.s[-1])
        qx, qy = self.position(s)
        th = self.heading_at(s)
        lateral = -(px - qx) * jnp.sin(th) + (py - qy) * jnp.cos(th)
        return s, lateral


class SpeedProfile(eqx.Module):
    """Target speed [m/s] as a piecewise-linear function of arc length [m] along the path
    (constant beyond the knots)."""

    s: jax.Array
    v: jax.Array

    def __call__(self, s):
        return jnp.interp(s, self.s, self.v)


def constant_speed(v: float) -> SpeedProfile:
    return SpeedProfile(s=jnp.array([0.0, 1.0]), v=jnp.array([v, v]))
