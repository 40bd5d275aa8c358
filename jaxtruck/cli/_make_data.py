"""`jaxtruck make-data`: synthetic recordings of identification runs with noise."""

from pathlib import Path

import jax

from ..estimation import MANOEUVRES, synthetic_recording
from ..io import save_params, save_recording
from ..model import TractorSemitrailer
from ..sim import IDENTIFICATION
from . import _common as c


def register(sub):
    runs = "; ".join(f"{name}: {scen}" + (" " + ", ".join(f"{k}={v:g}" for k, v in s.items())
                                          if s else "")
                     for name, (scen, s) in IDENTIFICATION.items())
    p = sub.add_parser(
        "make-data", help="synthetic recordings of identification manoeuvres with noise",
        description="Simulate manoeuvres with the (true) parameters and write one recording "
                    "per manoeuvre (inputs delta_f, kappa_left, kappa_right; measured the "
                    "signals it excites: vx where the speed changes, yaw_rate_t, yaw_rate_s, "
                    "roll_t, roll_s, ay_t, ay_s, articulation where it steers; white noise "
                    "0.01 m/s, 0.002 rad/s, 0.05 deg, 0.05 m/s^2) and true_params.toml into "
                    f"--out. The runs (scenario and settings, `jaxtruck scenarios`): {runs}.")
    c.add_params(p)
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--manoeuvres", default="all",
                   help=f"comma-separated: {', '.join(MANOEUVRES)} (default all)")
    p.add_argument("--seed", type=int, default=0, help="noise seed")
    p.add_argument("--dt", type=float, default=0.02, help="sample interval [s]")
    p.add_argument("--noise-free", action="store_true", help="no measurement noise")
    p.add_argument("--format", default="npz", choices=["npz", "csv"])
    p.set_defaults(func=run)


def run(args) -> int:
    params = c.load_params(args)
    names = MANOEUVRES if args.manoeuvres == "all" else c.names(args.manoeuvres)
    unknown = [m for m in names if m not in MANOEUVRES]
    if unknown or not names:
        raise c.UsageError(f"unknown --manoeuvres {unknown}; known: {', '.join(MANOEUVRES)}")
    if not args.dt > 0:
        raise c.UsageError(f"--dt must be > 0 [s], got {args.dt}")
    out, model = Path(args.out), TractorSemitrailer()
    keys = jax.random.split(jax.random.key(args.seed), len(names))
    recs = [synthetic_recording(model, params, m, key=k, dt=args.dt,
                                noise={} if args.noise_free else None)
            for m, k in zip(names, keys)]
    for rec in recs:  # everything simulated first: a failure writes nothing
        rec.meta.update(seed=args.seed, generator="jaxtruck make-data")
    for rec in recs:
        path = save_recording(rec, out / f"{rec.name}.{args.format}")
        print(f"wrote {path} ({len(rec.t)} samples, {', '.join(rec.measured)})")
    save_params(params, out / "true_params.toml")
    print(f"wrote {out / 'true_params.toml'}")
    return 0
