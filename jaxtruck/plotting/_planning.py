"""Figures of the robust planner against the rule. They take the named arrays of a
`jaxtruck plan` npz (`safety.PlanningComparison.arrays`)."""


from ._style import STYLE, plt


_LABELS = {"none": "no adaptation", "rule": "the rule", "plan-speed": "planner, speed",
           "plan-speed-offset": "planner, speed and offset"}


def _planners(arrays):
    return [m for m in ("plan-speed", "plan-speed-offset") if m in arrays["methods"]]


def plot_plans(arrays, plant: int = 0, title: str = ""):
    """The plans over the route for one plant: target speed and speed (top), the planned
    lateral offset (middle) and the trailer's lane margin (bottom) against arc length, one
    line per planner."""
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(3, 1, figsize=(7.5, 7.5), sharex=True, constrained_layout=True)
        for i, m in enumerate(_planners(arrays)):
            pre, c = m.replace("-", "_") + "_", f"C{i + 1}"
            s = arrays[pre + "s_path"][plant]
            ax[0].plot(s, 3.6 * arrays[pre + "vx"][plant], color=c, label=_LABELS[m])
            ax[0].plot(s, 3.6 * arrays[pre + "target"][plant], color=c, ls=":", lw=1)
            ax[1].plot(s, arrays[pre + "offset"][plant], color=c, label=_LABELS[m])
            ax[2].plot(s, arrays[pre + "lane_margin_s"][plant], color=c, label=_LABELS[m])
        ax[2].axhline(0.0, color="k", lw=0.8)
        ax[0].set_ylabel("speed [km/h]\n(dotted: target)")
        ax[1].set_ylabel("lateral offset [m]\n(> 0 left)")
        ax[2].set_ylabel("trailer's lane\nmargin [m]")
        ax[2].set_xlabel("arc length along the path [m]")
        ax[0].legend(loc="lower left")
        ax[0].set_title(title or f"plant {plant}: the plans over the route")
    return fig


def plot_plan_risk(arrays, title: str = ""):
    """Risk before and after each decision's optimisation: the largest constraining CVaR of
    the plan the decision started from against that of the plan it kept, every plant and
    decision, per planner; the target 0.9 as a line."""
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(1, 1, figsize=(5.5, 5.0), constrained_layout=True)
        for i, m in enumerate(_planners(arrays)):
            pre = m.replace("-", "_") + "_"
            cols = [0, 1, 2] + ([4] if m == "plan-speed-offset" else [])
            before = arrays[pre + "risk_start"][..., cols].max(-1).ravel()
            after = arrays[pre + "risk"][..., cols].max(-1).ravel()
            ax.scatter(before, after, s=8, alpha=0.5, color=f"C{i + 1}", label=_LABELS[m])
        top = max(ax.get_xlim()[1], ax.get_ylim()[1])
        ax.plot([0, top], [0, top], color="k", lw=0.8)
        ax.axhline(0.9, color="C3", lw=0.8, ls="--", label="target")
        ax.set_xlabel("risk of the starting plan [-]")
        ax.set_ylabel("risk of the plan kept [-]")
        ax.legend(loc="upper left")
        ax.set_title(title or "risk before and after each decision")
    return fig


def plot_plan_tradeoff(arrays, title: str = ""):
    """The speed-time trade-off per method: each plant's completion time against its peak
    LTR ratio (left) and against the trailer's worst lane margin (right)."""
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(1, 2, figsize=(9.0, 4.2), sharey=True, constrained_layout=True)
        for i, m in enumerate(arrays["methods"]):
            pre = str(m).replace("-", "_") + "_"
            t = arrays[pre + "t_complete"]
            ax[0].scatter(arrays[pre + "peak"][:, 2], t, s=12, color=f"C{i}",
                          label=_LABELS.get(str(m), str(m)))
            ax[1].scatter(arrays[pre + "margin_s"], t, s=12, color=f"C{i}")
        ax[0].axvline(1.0, color="C3", lw=0.8, ls="--")
        ax[1].axvline(0.0, color="C3", lw=0.8, ls="--")
        ax[0].set_xlabel("peak |LTR| / limit [-]")
        ax[1].set_xlabel("trailer's worst lane margin [m]")
        ax[0].set_ylabel("time to complete [s]")
        ax[0].legend(loc="best")
        fig.suptitle(title or "the speed-time trade-off")
    return fig


def plan_figures(arrays: dict, scenario: str, *, eps: float, plants: int) -> dict:
    """The figures of a `plan` npz: `<scenario>_plans`, `<scenario>_plan_risk` (with a
    planner) and `<scenario>_plan_tradeoff`."""
    head = f"{scenario}, eps {100 * eps:g} %, {plants} unknown plants"
    figs = {}
    if _planners(arrays):
        figs[f"{scenario}_plans"] = plot_plans(arrays, title=f"{scenario}: the plans, plant 0")
        figs[f"{scenario}_plan_risk"] = plot_plan_risk(arrays, title=head)
    figs[f"{scenario}_plan_tradeoff"] = plot_plan_tradeoff(arrays, title=head)
    return figs
