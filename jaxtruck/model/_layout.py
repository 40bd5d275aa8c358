"""Static per-station index arrays of an axle layout, and the two bodies' parameters stacked
(tractor, trailer): shared by the production evaluation and the AD statement of the model."""

import jax.numpy as jnp
import numpy as np

from ._params import TRACTOR, TRAILER, TruckParams


class StationLayout:
    """Static per-station index arrays derived from the axle structure (NumPy, not traced)."""

    def __init__(self, axles):
        n = axles.n
        unit = np.asarray(axles.unit)
        self.body = np.repeat(unit, 2)  # station -> unit (0 tractor, 1 trailer)
        self.side = np.tile([1.0, -1.0], n)  # +1 left, -1 right
        self.steered = np.repeat(np.asarray(axles.steered, float), 2)
        drv = np.repeat(np.asarray(axles.driven, float), 2)
        self.drive_left = drv * (self.side > 0)
        self.drive_right = drv * (self.side < 0)
        # (2, n_stations) and (2, n_groups): sums of station / group quantities per body
        self.S = np.stack([self.body == TRACTOR, self.body == TRAILER]).astype(float)
        self.S_axle = np.stack([unit == TRACTOR, unit == TRAILER]).astype(float)

    # elementwise forms (fusable by XLA) of gathers and per-body sums
    def spread(self, v):
        """Body quantity `(2,)` -> per station."""
        return self.S[0] * v[0] + self.S[1] * v[1]

    def spread_axles(self, v):
        """Body quantity `(2,)` -> per axle group."""
        return self.S_axle[0] * v[0] + self.S_axle[1] * v[1]

    def sum(self, v):
        """Per-station quantity -> sum per body `(2,)`."""
        return jnp.sum(self.S * v, -1)


def body_params(params: TruckParams):
    t, s = params.tractor, params.trailer
    st = lambda name: jnp.stack([getattr(t, name), getattr(s, name)])
    m, x_G, h = st("m"), st("x_G"), st("h")
    Ixx, Iyy, Izz, Ixz = st("Ixx"), st("Iyy"), st("Izz"), st("Ixz")
    z = jnp.zeros_like(Ixx)
    inertia = jnp.stack([jnp.stack([Ixx, z, -Ixz], -1), jnp.stack([z, Iyy, z], -1),
                         jnp.stack([-Ixz, z, Izz], -1)], -2)  # (2, 3, 3), sprung axes
    return m, x_G, h - params.h_H, inertia, st("cdA"), st("x_a"), st("h_a") - params.h_H
