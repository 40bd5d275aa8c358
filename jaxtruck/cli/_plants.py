"""The flags and metadata shared by the studies on unknown plants (`warn`, `plan`)."""

import sys

from . import _common as c


def add_unknown_plants(p, samples: str, default_samples: int = 100):
    """The flags of a study on unknown plants (`warn`, `plan`): the scenario, parameters and
    tyres, --eps, --plants, --samples and --seed, and the parameters drawn (--wrt)."""
    from ..model import PAPER_PARAMETERS

    c.add_scenario(p, "increasing-curve", closed_loop_only=True)
    c.add_params(p)
    c.add_tyres(p)
    p.add_argument("--eps", type=float, default=0.15, help="relative half-width of the uniform "
                                                           "distribution (a fraction)")
    p.add_argument("--plants", type=int, default=50, help="true plants (unknown to the "
                                                          "supervisor)")
    c.add_sampling(p, f"{samples} (default {default_samples})")
    p.set_defaults(samples=default_samples)
    p.add_argument("--wrt", default=",".join(PAPER_PARAMETERS), help="comma-separated dotted "
                   "names of the uncertain parameters (the paper's six)")


def add_limits(p):
    p.add_argument("--roll-limit", type=float, default=4.0, help="roll limit [deg]")
    p.add_argument("--ltr-limit", type=float, default=0.8, help="load-transfer ratio limit [-]")


def machine_metadata(args) -> dict:
    """Where and when a command ran: its command line, the date (UTC), the platform, the CPU
    count and the devices."""
    import os
    import platform
    import time

    argv = getattr(args, "argv", sys.argv[1:])
    return {"command": " ".join(["jaxtruck", *argv]),
            "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "platform": platform.platform(), "cpu_count": os.cpu_count(),
            "python": platform.python_version(), **c.devices_metadata()}
