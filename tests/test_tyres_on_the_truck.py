"""The saturating tyres on the truck: at small slip the matched Magic Formula tyre is the
paper's linear tyre; on a low-friction tyre the truck slides out of the increasing curve where
the linear tyre holds it, with every lateral force within the tyre's peak friction and every
normal load >= 0 (run as the command line runs it)."""

import re
from importlib.resources import files

import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck.cli import main


P = jt.TruckParams.nominal()
TRUCK_TIR = files("jaxtruck.model") / "data" / "truck_315_80R22.5.tir"


SMALL = jt.ramp_steer(delta_final_deg=1.0, duration=5.0, dt_save=0.05)
COAST = jt.OpenLoop(jt.Ramp(np.radians(1.0), 5.0))  # the same steering, no drive slip


def _differences(tyre, controller=None):
    lin = np.asarray(jt.simulate(jt.TractorSemitrailer(), SMALL, P, controller=controller).x)
    sat = np.asarray(jt.simulate(jt.TractorSemitrailer(tyre=tyre), SMALL, P,
                                 controller=controller).x)
    return {n: np.abs(sat[:, i] - lin[:, i]).max() / np.abs(lin[:, i]).max()
            for n in ("roll_t", "roll_s", "yaw_rate_t", "yaw_rate_s")
            for i in [jt.STATE_NAMES.index(n)]}


@pytest.mark.parametrize("tyre", [jt.MagicFormula.matched(), jt.FialaTyre()],
                         ids=["magic-formula", "fiala"])
def test_at_small_slip_a_saturating_tyre_is_the_linear_tyre(tyre):
    """Ramp steer to 1 deg at 50 km/h, coasting (no drive slip): roll and yaw rate of both
    units within 1 % of the linear tyre's (measured: 0.4 % Magic Formula, under 1 % Fiala).
    What differs at larger slip is saturation and load sensitivity."""
    assert max(_differences(tyre, COAST).values()) <= 0.01


@pytest.mark.extended  # (two more solves)
def test_equal_drive_slips_on_unequal_loads_turn_the_truck():
    """With the speed held by the slip controller (equal slip on both drive wheels) the
    Magic Formula tyre's slip stiffness, proportional to the load, gives the more loaded outer
    drive wheel the larger force: a yaw moment towards the inside of the turn that the linear
    tyre (equal forces) lacks, as a locked differential would. Roll and yaw rate then exceed
    the linear tyre's by 1.5-2.5 % (measured 1.7-2.0 %), not less."""
    d = _differences(jt.MagicFormula.matched())
    assert 0.015 <= min(d.values()) and max(d.values()) <= 0.025


@pytest.mark.slow  # (44 s on 2 cores: two command-line runs; `pytest -m slow`)
def test_a_low_friction_tyre_slides_out_where_the_linear_tyre_holds(tmp_path):
    low = re.sub(r"(?m)^(LMU[XY]\s*=\s*)\S+", r"\g<1>0.35", TRUCK_TIR.read_text())
    tir = tmp_path / "low-friction.tir"
    tir.write_text(low)
    runs = {}
    for tyres in ("linear", str(tir)):
        out = tmp_path / f"{len(runs)}.npz"
        status = main(["simulate", "--scenario", "increasing-curve", "--tyres", tyres,
                       "--out", str(out), "--quiet"])
        assert status in (0, 3)
        with np.load(out) as f:
            runs[tyres] = {k: f[k] for k in f.files}
    lin, mf = runs["linear"], runs[str(tir)]
    st = P.axles.station_names()
    # the linear tyre keeps the tractor within 0.1 m of the path, the low-friction one not
    assert np.abs(lin["lateral_t"]).max() < 0.1
    assert np.abs(mf["lateral_t"]).max() > 3.5  # a lane width off the road
    # every normal load >= 0 and every |F_y| within the peak friction times the load: per
    # tyre at F_z / n the peak is D_y = (PDY1 + PDY2 df_z) LMUY F_z (no shifts in the file)
    c = jt.model.read_tir(tir)
    fnom = c.number("VERTICAL", "FNOMIN")
    pdy1, pdy2 = c.number("LATERAL_COEFFICIENTS", "PDY1"), c.number("LATERAL_COEFFICIENTS",
                                                                    "PDY2")
    for j, name in enumerate(st):
        fz, fy = mf[f"Fz_{name}"], mf[f"Fy_{name}"]
        n = P.axles.n_tyres[j // 2]
        assert fz.min() >= 0.0
        peak = (pdy1 + pdy2 * (fz / n - fnom) / fnom) * 0.35 * fz
        assert np.all(np.abs(fy) <= peak * (1 + 1e-9) + 1e-6), name
