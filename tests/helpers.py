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


def saturating_data():
    """Recordings of a truck whose tyres saturate at mu F_z (mu = 0.5, a wet road), which the
    8-DOF core with linear tyres cannot represent, and that truck (the data's true model):
    five training runs at 60 km/h, four held out: a slower, smaller slalom, a 3 deg ramp
    steer, a slalom at 50 km/h (a speed not trained on) and a 3.5 deg ramp held for 4 s
    (steady cornering on saturated tyres)."""
    import jax
    import numpy as np

    import jaxtruck as jt
    from jaxtruck.estimation import MEASURED, Experiment, manoeuvre, synthetic_recording

    truth = jt.TruckParams.nominal().update({"mu": 0.5})
    plant = jt.TractorSemitrailer(tyre=jt.LinearTyre(saturate=True))

    def steer(name, signal, duration, kmh=60.0):
        v = kmh / 3.6
        return jt.Scenario(name=name, duration=duration, speed=v,
                           controller=jt.SteerWithSpeedControl(signal, jt.Constant(v)))

    def rec(sc, seed):
        return Experiment.from_recording(synthetic_recording(
            plant, truth, sc, key=jax.random.key(seed), dt=0.05, measured=MEASURED["slalom"]))

    train = [rec(manoeuvre(n), i) for i, n in
             enumerate(("ramp-steer", "slalom", "lane-change", "sine-steer"))]
    train.append(rec(steer("slalom-0.05-0.4Hz", jt.Sine(0.05, 0.4, 0.5), 8.0), 5))
    test = [rec(steer("slalom-0.06-0.25Hz", jt.Sine(0.06, 0.25, 0.5), 10.0), 11),
            rec(steer("ramp-3deg", jt.Ramp(np.radians(3.0), 5.0), 5.0), 12),
            rec(steer("slalom-50kmh-0.07-0.3Hz", jt.Sine(0.07, 0.3, 0.5), 10.0, 50.0), 13),
            rec(steer("ramp-3.5deg-hold", jt.Ramp(np.radians(3.5), 4.0), 8.0), 16)]
    return plant, truth, train, test


def host_case(repeat: int = 1, devices=None, sensitivity: bool = False) -> dict:
    """The small ensemble the host tests compare across processes (`test_host.py`): a 1 s open
    ramp steer of trucks with two trailer masses and CoG heights (`repeat` times over), RK4 in
    the scan; with `sensitivity`, also the forward-mode sensitivity of one nominal Tsit5 run to
    the trailer's CoG height. Returns {"x": states, "J": sensitivity}; runs in whatever
    process imports it, so a child started with other XLA flags computes the same case."""
    import diffrax
    import jax

    import jaxtruck as jt
    from jaxtruck.uncertainty import parameter_sets, rollout

    sc = jt.Scenario(name="r", duration=1.0, speed=50 / 3.6, controller=jt.OpenLoop(
        steer=jt.Ramp(np.radians(8.0), 1.0)), dt_save=0.05)
    p = jt.TruckParams.nominal()
    ps = parameter_sets(p, ("trailer.m", "trailer.h"),
                        np.array([[3.0e4, 2.0], [4.0e4, 2.3]] * repeat))
    out = {"x": np.asarray(rollout(jt.TractorSemitrailer(), sc, ps, devices=devices, solve=(
        jt.SolveConfig(solver=jt.RK4(), dt0=0.05, fixed_steps=20))).trajectory.x)}
    if sensitivity:
        out["J"] = np.asarray(jax.jacfwd(lambda q: jt.simulate(
            jt.TractorSemitrailer(), sc, q, outputs=False,
            adjoint=diffrax.ForwardMode()).x)(p).trailer.h)
    return out


def hoisted_loop() -> bool:
    """Whether this process's XLA compiles a `lax.scan` over 10 000 numbers into one kernel (a
    call marked `xla_cpu_small_call`: `configure_host(fused_loops=True)`; XLA's own threshold
    fuses only loops of a few hundred bytes)."""
    import jax
    import jax.numpy as jnp

    step = lambda c, t: (jnp.sin(c) + t, c)  # noqa: E731
    f = jax.jit(lambda x: jax.lax.scan(step, x, jnp.arange(20.0))[0])
    return "xla_cpu_small_call" in f.lower(jnp.ones(10_000)).compile().as_text()


def child_process(code: str, out, env_flags: str | None = None, timeout: int = 300) -> dict:
    """Run `code` in a fresh Python process with float64, `helpers` importable and XLA_FLAGS
    set to `env_flags` (None: unset); `code` saves its results with `save(**arrays)` to the
    npz file `out`. Returns the loaded arrays."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    if env_flags is not None:
        env["XLA_FLAGS"] = env_flags
    head = (f"import sys, numpy as np, jax\njax.config.update('jax_enable_x64', True)\n"
            f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
            f"save = lambda **a: np.savez({str(out)!r}, **a)\n")
    subprocess.run([sys.executable, "-c", head + code], env=env, check=True, timeout=timeout)
    return dict(np.load(out))
