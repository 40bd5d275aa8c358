"""Paths through points of one's own (`Path.from_points`), and the check that a path does not
come back close to itself (where the nearest-point search of `Path.project` could jump).

The points are joined by a natural cubic spline in the chord length (its curvature is zero at
both ends), resampled every `DS` of arc length; heading and curvature are the spline's own, so
the path's Hermite interpolation is consistent with them. A straight of `lead` metres is put
before the first point and one of `tail` metres after the last, along the end headings.
"""

import numpy as np

from .._errors import InputError


class ScenarioError(InputError):
    """A scenario setting or a route that cannot be used; the message names it and its unit."""


MIN_RADIUS = 8.0  # [m] the tightest curve a route may have (a tractor-semitrailer's path)
MIN_GAP = 10.0  # [m] how close a path may come back to itself (30 m or more along it)


def _spline_second_derivatives(u, v):
    """The second derivatives at the knots `u` of the natural cubic spline through `v`
    (tridiagonal system, Thomas algorithm)."""
    n = len(u)
    h = np.diff(u)
    if n < 3:
        return np.zeros(n)
    a, b, c = h[:-1], 2 * (h[:-1] + h[1:]), h[1:].copy()
    d = 6 * (np.diff(v)[1:] / h[1:] - np.diff(v)[:-1] / h[:-1])
    for i in range(1, n - 2):  # forward sweep
        w = a[i] / b[i - 1]
        b[i] -= w * c[i - 1]
        d[i] -= w * d[i - 1]
    m = np.zeros(n)
    m[n - 2] = d[-1] / b[-1]
    for i in range(n - 4, -1, -1):  # back substitution
        m[i + 1] = (d[i] - c[i] * m[i + 2]) / b[i]
    return m


def _spline(u, v, m, q):
    """(value, first, second derivative) of the spline (knots `u`, values `v`, second
    derivatives `m`) at `q`."""
    i = np.clip(np.searchsorted(u, q, side="right") - 1, 0, len(u) - 2)
    h = u[i + 1] - u[i]
    a, b = (u[i + 1] - q) / h, (q - u[i]) / h
    val = a * v[i] + b * v[i + 1] + ((a**3 - a) * m[i] + (b**3 - b) * m[i + 1]) * h**2 / 6
    d1 = (v[i + 1] - v[i]) / h + ((1 - 3 * a**2) * m[i] + (3 * b**2 - 1) * m[i + 1]) * h / 6
    d2 = a * m[i] + b * m[i + 1]
    return val, d1, d2


def _checked_points(x, y):
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.ndim != 1 or x.shape != y.shape or x.size < 2:
        raise ScenarioError(f"route: x and y [m] must be two columns of the same length >= 2, "
                            f"got shapes {x.shape} and {y.shape}")
    bad = np.flatnonzero(~(np.isfinite(x) & np.isfinite(y)))
    if bad.size:
        raise ScenarioError(f"route: point {bad[0] + 1} is not finite (x, y [m])")
    step = np.hypot(np.diff(x), np.diff(y))
    if np.any(step < 0.1):
        k = int(np.argmax(step < 0.1))
        raise ScenarioError(f"route: points {k + 1} and {k + 2} are {step[k]:.3g} m apart; "
                            f"consecutive points must be at least 0.1 m apart")
    return x, y, np.concatenate([[0.0], np.cumsum(step)])


def resample(x, y, ds: float):
    """The spline through the points `x`, `y` [m] on an arc-length grid of about `ds` [m]:
    (s, x, y, heading [rad], curvature [1/m]) arrays."""
    x, y, u = _checked_points(x, y)
    mx, my = _spline_second_derivatives(u, x), _spline_second_derivatives(u, y)
    dense = np.linspace(0.0, u[-1], max(int(u[-1] / (0.05 * ds)), 2) + 1)
    _, dx, _ = _spline(u, x, mx, dense)
    _, dy, _ = _spline(u, y, my, dense)
    speed = np.hypot(dx, dy)
    s_dense = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(dense))])
    s = np.linspace(0.0, s_dense[-1], max(int(round(s_dense[-1] / ds)), 1) + 1)
    q = np.interp(s, s_dense, dense)
    (px, dx, ddx), (py, dy, ddy) = _spline(u, x, mx, q), _spline(u, y, my, q)
    heading = np.unwrap(np.arctan2(dy, dx))
    curvature = (dx * ddy - dy * ddx) / np.hypot(dx, dy) ** 3
    return s, px, py, heading, curvature, u, q


def from_points(x, y, *, ds: float, lead: float, tail: float):
    """Arrays of a path through the points (see the module docstring): s, x, y, heading,
    curvature, curvature at each cell's end; and the heading at the first point."""
    s, px, py, heading, kappa, u, q = resample(x, y, ds)
    tight = np.abs(kappa) > 1.0 / MIN_RADIUS
    if tight.any():
        k = int(np.argmax(np.abs(kappa)))
        near = int(np.clip(np.searchsorted(u, q[k]), 1, len(u) - 1))
        raise ScenarioError(
            f"route: the curve near points {near}-{near + 1} has a radius of "
            f"{1.0 / abs(kappa[k]):.3g} m; a tractor-semitrailer needs at least {MIN_RADIUS:g} "
            f"m (move the points apart, or round the corner with more points)")
    n_lead, n_tail = max(int(round(lead / ds)), 1), max(int(round(tail / ds)), 1)
    back = np.linspace(-lead, 0.0, n_lead + 1)[:-1]
    ahead = np.linspace(0.0, tail, n_tail + 1)[1:]
    h0, h1 = heading[0], heading[-1]
    xs = np.concatenate([px[0] + back * np.cos(h0), px, px[-1] + ahead * np.cos(h1)])
    ys = np.concatenate([py[0] + back * np.sin(h0), py, py[-1] + ahead * np.sin(h1)])
    ss = np.concatenate([back + lead, s + lead, s[-1] + lead + ahead])
    th = np.concatenate([np.full(n_lead, h0), heading, np.full(n_tail, h1)])
    kk = np.concatenate([np.zeros(n_lead), kappa, np.zeros(n_tail)])
    return ss, xs, ys, th, kk, np.concatenate([kk[1:], kk[-1:]]), float(h0)


def check_self_approach(s, x, y, *, min_gap: float = MIN_GAP, where: str = "route") -> None:
    """`ScenarioError` if two points of a path at least 3 `min_gap` apart along it are less
    than `min_gap` [m] apart in the plane (the path comes back on itself)."""
    s, x, y = (np.asarray(a)[::4] for a in (s, x, y))  # every metre is enough
    far = np.abs(s[:, None] - s[None, :]) >= 3 * min_gap
    d = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :])
    close = far & (d < min_gap)
    if close.any():
        i, j = np.unravel_index(np.argmax(close), close.shape)
        raise ScenarioError(
            f"{where}: the path comes back within {d[i, j]:.3g} m of itself (at arc lengths "
            f"{s[min(i, j)]:.0f} m and {s[max(i, j)]:.0f} m); a path must keep {min_gap:g} m "
            f"from its own other parts")
