"""`jaxtruck simulate`: one run of a scenario, every state, input and output by name."""

from ..io import SIMULATE, save_figure
from ..model import INPUT_NAMES
from ..sim import run_scenario
from . import _common as c


def register(sub):
    p = sub.add_parser("simulate", help="simulate a scenario and write an npz / plot",
                       description="Simulate one scenario (named, a scenario file or a route) "
                                   "and write every state, input and output by name. npz "
                                   "layout: " + SIMULATE.text())
    c.add_scenario(p, "ramp-steer")
    c.add_params(p)
    c.add_out(p, "RUN.npz")
    p.add_argument("--plot", metavar="RUN.png", help="draw the main time series (the plan "
                                                     "view of a closed-loop run)")
    c.add_solver(p, 1e-6, 1e-8)
    p.set_defaults(func=run)


def run(args) -> int:
    params, scenario = c.load_params(args), c.scenario(args)
    result = run_scenario(scenario, params, solve=c.solve(args))
    arrays, s = result.arrays(), result.summary()
    if args.out:
        meta = c.run_metadata(args, params, scenario, duration_s=scenario.duration,
                              state_names=list(result.trajectory.state_names),
                              input_names=list(INPUT_NAMES),
                              units=result.units())
        meta["solver"].update(num_steps=s["num_steps"],
                              num_rejected_steps=s["num_rejected_steps"], result=s["result"])
        if scenario.path is not None:
            meta["path"] = {"lane_width_m": scenario.path.lane_width,
                            "arrays": ["path_s", "path_x", "path_y", "path_heading"]}
        c.write_npz(args.out, arrays, meta, SIMULATE)
    if args.plot:
        from ..plotting import run_figure

        lane = None if scenario.path is None else scenario.path.lane_width
        save_figure(run_figure(arrays, params, lane, title=f"jaxtruck: {scenario.name}"),
                    args.plot)
        print(f"wrote {args.plot}")
    line = (f"{scenario.name}: {'ok' if s['success'] else 'FAILED'}, {s['num_steps']} steps, "
            f"{s['seconds']:.2f} s wall (incl. compile); speed {s['speed_kmh'][0]:.2f}-"
            f"{s['speed_kmh'][1]:.2f} km/h, peak |LTR| {s['peak_abs_LTR']:.3f}")
    if "lateral_t_m" in s:
        line += (f", tractor lateral deviation RMS {s['lateral_t_m']['rms']:.3f} m, max "
                 f"{s['lateral_t_m']['max']:.3f} m")
    print(line)
    return 0 if s["success"] else 1
