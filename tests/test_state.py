import jax.numpy as jnp
import numpy as np

import jaxtruck as jt
from jaxtruck import TruckInput, TruckParams, TruckState


def test_state_names_follow_model_md_order():
    names = jt.STATE_NAMES
    assert len(names) == 24 and len(set(names)) == 24
    assert names[:6] == ("vx", "vy", "x_t", "y_t", "x_s", "y_s")
    assert names.index("yaw_rate_t") == 8 and names.index("yaw_s") == 17
    assert names[18:] == tuple(f"alpha_{g}_{s}" for g in ("front", "drive", "trailer")
                               for s in "LR")
    assert jt.INPUT_NAMES == ("delta_f", "kappa_left", "kappa_right")
    assert len(jt.state_units(TruckParams.nominal().axles)) == 24


def test_named_state_round_trip_and_meaning():
    x = jnp.arange(24.0)
    s = TruckState.unravel(x)
    np.testing.assert_array_equal(s.ravel(), x)
    assert float(s.vx) == 0 and float(s.yaw[1]) == jt.STATE_NAMES.index("yaw_s")
    assert float(s.roll_rate[0]) == jt.STATE_NAMES.index("roll_rate_t")
    assert float(s.alpha[-1]) == jt.STATE_NAMES.index("alpha_trailer_R")
    xb = jnp.stack([x, 2 * x])  # batched
    np.testing.assert_array_equal(TruckState.unravel(xb).ravel(), xb)
    u = TruckInput.unravel(jnp.array([0.1, 0.2, 0.3]))
    assert float(u.kappa_right) == 0.3
    np.testing.assert_array_equal(u.ravel(), [0.1, 0.2, 0.3])


def test_straight_running_puts_the_hitch_at_the_origin():
    p = TruckParams.nominal()
    s = TruckState.unravel(jt.straight_running(p, 12.0))
    assert float(s.vx) == 12.0
    np.testing.assert_array_equal(s.pos, [1.9, 0.0, -5.6, 0.0])
    out = jt.TractorSemitrailer().outputs(s.ravel(), jnp.zeros(3), p)
    assert abs(float(out.hitch_x)) < 1e-12 and abs(float(out.hitch_y)) < 1e-12
