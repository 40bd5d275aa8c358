"""`jaxtruck params`: the parameter set as TOML, and `jaxtruck scenarios`: the named scenarios
with their settings."""

import sys

from ..io import params_to_toml
from ..sim import ROUTE_SETTINGS, SCENARIOS
from . import _common as c


def register(sub):
    p = sub.add_parser("params", help="print the (nominal or given) parameters as TOML")
    c.add_params(p)
    p.set_defaults(func=run)
    s = sub.add_parser("scenarios", help="list the named scenarios and their settings")
    s.set_defaults(func=scenarios)


def run(args) -> int:
    sys.stdout.write(params_to_toml(c.load_params(args)))
    return 0


def scenarios(args) -> int:
    for spec in SCENARIOS.values():
        print(f"{spec.name}{' (closed loop)' if spec.closed_loop else ''}: {spec.doc}")
        for s in spec.settings:
            print(f"  {s.name} = {s.default:g} [{s.unit}]  {s.doc}")
    print("a route of x, y points (--scenario FILE.csv, closed loop):")
    for s in ROUTE_SETTINGS:
        print(f"  {s.name} = {s.default:g} [{s.unit}]  {s.doc}")
    return 0
