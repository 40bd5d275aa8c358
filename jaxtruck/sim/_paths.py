"""Reference paths parametrised by arc length: straight, arc, clothoid, lane change, and their
concatenation; differentiable nearest-point and look-ahead queries.

A path is built on the host from segments, each a curvature profile kappa(s) [1/m] over its
length [m]; heading and position are integrated on a fine grid (`DS` = 0.25 m) by Simpson's rule
(exact for the heading of straights, arcs and clothoids, fourth order for the lane change;
position within 1e-6 m of the Fresnel integrals over a 200 m clothoid, a test checks it), and
stored as arrays. Queries interpolate between grid points by cubic Hermite polynomials
(position with the headings as tangents, heading with the curvatures as derivatives), so
position and heading are continuously differentiable in s, and every query is differentiable
in the query point, with no Python control flow on traced values.

The nearest point of a query point P is found by a coarse search over every 20th grid point
(5 m), a fine search in a fixed window of +-10 m around the best coarse point, a projection
onto the tangent there and two Newton steps on the interpolated path; the arc length found is
differentiable in P (the discrete searches have zero derivative, the projection and Newton
steps carry it). Paths must not come back within about 10 m of themselves (none of the
scenarios' do).

The path is the centre line of the lane: lane edges lie `lane_width / 2` [m] (default 3.5 m
lane) to each side, following the path through lane changes.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import AnyArray, Float
from . import _routes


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
            raise _routes.ScenarioError(f"segment length = {self.length} [m] must be > 0")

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
        raise _routes.ScenarioError("arc radius [m] must be non-zero")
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

    s: Float[AnyArray, " grid"]
    x: Float[AnyArray, " grid"]
    y: Float[AnyArray, " grid"]
    heading: Float[AnyArray, " grid"]
    curvature: Float[AnyArray, " grid"]
    _curvature_end: Float[AnyArray, " grid"]  # curvature at the end of each cell (jumps at joins)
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
        kappa_end = np.concatenate([k1, k1[-1:]])
        return cls(s=jnp.asarray(s), x=jnp.asarray(x), y=jnp.asarray(y), heading=jnp.asarray(th),
                   curvature=jnp.asarray(kappa), _curvature_end=jnp.asarray(kappa_end),
                   lane_width=lane_width)

    @classmethod
    def from_points(cls, x, y, *, lane_width: float = 3.5, lead: float = 20.0,
                    tail: float = 80.0) -> tuple["Path", float]:
        """The path through the points `x`, `y` [m] (a natural cubic spline, `_routes`), with
        `lead` metres of straight before the first point and `tail` after the last; and the
        heading [rad] at the first point. `ScenarioError` for points that do not make a road:
        fewer than 2, not finite, closer than 0.1 m, a curve tighter than 8 m radius, or a
        path that comes back within 10 m of itself."""
        s, px, py, th, k0, k1, heading = _routes.from_points(x, y, ds=DS, lead=lead, tail=tail)
        _routes.check_self_approach(s, px, py)
        path = cls(s=jnp.asarray(s), x=jnp.asarray(px), y=jnp.asarray(py),
                   heading=jnp.asarray(th), curvature=jnp.asarray(k0),
                   _curvature_end=jnp.asarray(k1), lane_width=lane_width)
        return path, heading

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def _cell(self, s):
        """Grid cell of arc length `s` (clamped to the path) and the position in it."""
        s = jnp.clip(s, self.s[0], self.s[-1])
        i = jnp.clip(jnp.searchsorted(self.s, s, side="right") - 1, 0, self.s.shape[0] - 2)
        i = jax.lax.stop_gradient(i)
        h = self.s[i + 1] - self.s[i]
        return i, (s - self.s[i]) / h, h

    def frame(self, s):
        """(x, y [m], heading [rad], curvature [1/m]) at arc length `s` [m], from one grid-cell
        lookup: cubic Hermite interpolation of the position with the grid headings as tangents
        and of the heading with the curvatures as derivatives (both continuously
        differentiable in s), the curvature linear in each cell, as the segments."""
        i, u, h = self._cell(s)
        h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
        h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
        th0, th1 = self.heading[i], self.heading[i + 1]
        k0, k1 = self.curvature[i], self._curvature_end[i]
        x = h00 * self.x[i] + h10 * h * jnp.cos(th0) + h01 * self.x[i + 1] + h11 * h * jnp.cos(th1)
        y = h00 * self.y[i] + h10 * h * jnp.sin(th0) + h01 * self.y[i + 1] + h11 * h * jnp.sin(th1)
        heading = h00 * th0 + h10 * h * k0 + h01 * th1 + h11 * h * k1
        return x, y, heading, k0 + u * (k1 - k0)

    def position(self, s):
        """(x, y) [m] at arc length `s` [m] (clamped to the path), see `frame`."""
        x, y, _, _ = self.frame(s)
        return x, y

    def heading_at(self, s):
        """Heading [rad] at arc length `s`, see `frame`."""
        return self.frame(s)[2]

    def curvature_at(self, s):
        """Curvature [1/m] at arc length `s`, see `frame`."""
        return self.frame(s)[3]

    def project(self, px, py):
        """(arc length [m], signed lateral offset [m], > 0 left of the path) of the nearest
        path point to (px, py). Differentiable in (px, py)."""
        xs, ys = self.x, self.y
        n = xs.shape[0]
        coarse = jnp.argmin((xs[::_COARSE] - px) ** 2 + (ys[::_COARSE] - py) ** 2) * _COARSE
        lo = jnp.clip(coarse - _WINDOW, 0, max(n - 2 * _WINDOW - 1, 0))
        wx = jax.lax.dynamic_slice_in_dim(xs, lo, min(2 * _WINDOW + 1, n))
        wy = jax.lax.dynamic_slice_in_dim(ys, lo, min(2 * _WINDOW + 1, n))
        i = jax.lax.stop_gradient(lo + jnp.argmin((wx - px) ** 2 + (wy - py) ** 2))
        # projection onto the tangent at the grid point, then two Newton steps on the smooth
        # interpolated path: s is smooth in (px, py) whichever grid point the search found,
        # and its derivative is the tangent / (1 - kappa * offset)
        c, s_ = jnp.cos(self.heading[i]), jnp.sin(self.heading[i])
        s = self.s[i] + (px - xs[i]) * c + (py - ys[i]) * s_
        for _ in range(2):
            qx, qy, th, k = self.frame(s)
            dx, dy = px - qx, py - qy
            lateral = -dx * jnp.sin(th) + dy * jnp.cos(th)
            s = jnp.clip(s + (dx * jnp.cos(th) + dy * jnp.sin(th)) / (1.0 - k * lateral),
                         self.s[0], self.s[-1])
        qx, qy, th, _ = self.frame(s)
        return s, -(px - qx) * jnp.sin(th) + (py - qy) * jnp.cos(th)


class SpeedProfile(eqx.Module):
    """Target speed [m/s] as a function of arc length [m] along the path: smoothstep
    transitions `v_i + (v_i+1 - v_i) (3 x^2 - 2 x^3)` between the knots `(s_i, v_i)`, constant
    beyond them. Continuously differentiable, so the PI slip command has no kinks (which keeps
    the stored inputs exactly replayable); a linear ramp between two knots becomes an S-curve
    with 1.5 times the mean acceleration at its middle."""

    s: Float[AnyArray, " knots"]
    v: Float[AnyArray, " knots"]

    def __call__(self, s):
        i = jnp.clip(jnp.searchsorted(self.s, s, side="right") - 1, 0, self.s.shape[0] - 2)
        i = jax.lax.stop_gradient(i)
        x = jnp.clip((s - self.s[i]) / (self.s[i + 1] - self.s[i]), 0.0, 1.0)
        return self.v[i] + (self.v[i + 1] - self.v[i]) * x * x * (3.0 - 2.0 * x)


def constant_speed(v: float) -> SpeedProfile:
    """A constant target speed `v` [m/s]."""
    return SpeedProfile(s=jnp.array([0.0, 1.0]), v=jnp.array([v, v]))
