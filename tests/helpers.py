"""Shared tolerances and helpers for the tests."""

import jax.numpy as jnp
import numpy as np

from jaxtruck import TruckParams


ROUNDOFF = dict(rtol=1e-12, atol=1e-9)  # two formulations of the same equations


def central_diff(f, p: TruckParams, name: str, rel_step: float = 1e-6):
    """(f(p + h) - f(p - h)) / 2h for the parameter called `name`, h relative to its value."""
    v = float(p.get(name))
    h = rel_step * abs(v)
    return (np.asarray(f(p.set(name, v + h))) - np.asarray(f(p.set(name, v - h)))) / (2 * h)


def perturbed_state(p: TruckParams, rng, speed=15.0, scale=0.05):
    """A random state near straight running (angles and rates of order `scale`)."""
    from jaxtruck import straight_running

    x = np.asarray(straight_running(p, speed)).copy()
    x[1] = rng.normal() * 0.5
    x[6:12] = rng.normal(size=6) * scale
    x[12:18] = rng.normal(size=6) * scale
    x[18:] = rng.normal(size=x.size - 18) * scale
    return jnp.asarray(x)


def assert_fits_layout(layout, path, **vocab):
    """The npz (with its JSON metadata) or JSON file at `path` matches `layout`: every key is
    in it, every key written always is there, shapes and dtypes agree; and the metadata has
    the layout's keys. `vocab`: the names placeholders stand for (`state=STATE_NAMES`)."""
    import json

    if str(path).endswith(".json"):
        doc = json.loads(open(path).read())
        problems = layout.validate(doc, vocab)
    else:
        with np.load(path) as f:
            arrays = {k: f[k] for k in f.files}
        meta = json.loads(str(arrays["metadata"]))
        problems = layout.validate(arrays, vocab, metadata=meta)
        assert meta.get("layout", layout.text()) == layout.text()
    assert not problems, problems
