"""The thesis's studies in reduced form: each runs, writes its files, and its key claim holds
on its own numbers."""

import pytest

import smpc_gym  # noqa: F401
from smpc_gym.studies import STUDIES, run_study


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("studies")


def _files_written(out, name):
    for ext in ("csv", "md", "png"):
        assert (out / f"{name}.{ext}").stat().st_size > 100


def test_risk_clearance_grows_with_p_and_boundary_falls_with_uncertainty(out):
    res = run_study("risk", out, quick=True)
    _files_written(out, "risk")
    sweep = [r for r in res.rows if r["part"] == "p_sweep"]
    clear = [r["planned_clearance_m"] for r in sweep]
    assert clear == sorted(clear) and clear[-1] > clear[0] + 0.2
    assert res.claims["the largest feasible p falls as the uncertainty grows"]


def test_location_margin_grows_with_place_in_horizon(out):
    res = run_study("location", out, quick=True)
    _files_written(out, "location")
    gam = [r["gamma_m"] for r in res.rows]
    assert gam == sorted(gam) and gam[-1] > gam[0] + 0.05
    assert res.rows[-1]["margin_over_mpc_m"] > res.rows[0]["margin_over_mpc_m"]


def test_crosswind_forecast_aware_beats_blind(out):
    res = run_study("crosswind", out, quick=True)
    _files_written(out, "crosswind")
    by = {r["agent"]: r["ey_rms_m"] for r in res.rows}
    assert by["SMPC forecast-aware"] < 0.5 * by["SMPC forecast-blind"]


def test_uncertainty_band_exit_falls_with_sigma_scale(out):
    res = run_study("uncertainty", out, quick=True)
    _files_written(out, "uncertainty")
    lo, hi = res.rows
    assert hi["band_exit_rate_20"] < lo["band_exit_rate_20"]
    assert hi["z_std_20"] < lo["z_std_20"]  # a wider Sigma normalises the same errors more
    # the normalised executed error is not calibrated by Sigma_w (replanning dominates); the
    # study says so and its claim is checked, so a z_std far from its reported meaning is seen
    assert lo["z_std_20"] > 3.0 and all(res.claims.values())


def test_forms_both_converge_quadratic_no_less_conservative(out):
    res = run_study("forms", out, quick=True)
    _files_written(out, "forms")
    sh = {r["form"]: r for r in res.rows if r["mode"] == "single_horizon"}
    assert all(r["status"] == "optimal" and r["iterations"] < 30 for r in sh.values())
    lin, quad = sh["linear"]["clearance_m"], sh["quadratic"]["clearance_m"]
    # the quadratic form's linearisation lies beyond the tangent: never less conservative
    assert lin > -0.05 and quad >= lin - 0.02 and abs(quad - lin) < 0.15


def test_unknown_study_or_option_is_refused():
    with pytest.raises(ValueError, match="unknown study 'risks'"):
        run_study("risks")
    with pytest.raises(ValueError, match="unknown option.*'pp'.*study 'risk'"):
        run_study("risk", config={"pp": [0.5]})
    assert set(STUDIES) == {"risk", "location", "crosswind", "uncertainty", "forms", "accuracy",
                            "calibration", "horizon"}


def test_accuracy_refinement_recovers_the_reference_margin(out):
    # on raw detections (no tracking), whose per-step jitter exposes OSQP's eps-1e-3 error
    res = run_study("accuracy", out, quick=True, config={"tracking": False})
    _files_written(out, "accuracy")
    by = {r["planner"]: r for r in res.rows}
    rt, ref = by["eps 1e-3, no refinement"], by["reference, eps 1e-5"]
    refined = by["refined, budget 500"]
    # on the bodies, this seed: realtime 0.46 m, ADMM-refined 0.51 m, reference
    # 0.64 m; the exact paths close the gap the refinement leaves
    assert rt["mean_min_clearance_m"] < refined["mean_min_clearance_m"] - 0.03
    assert refined["mean_min_clearance_m"] < ref["mean_min_clearance_m"]
    assert rt["max_violation_m"] > 0.02 and refined["max_violation_m"] < rt["max_violation_m"]
    for solver in ("piqp", "hybrid", "daqp"):  # the exact paths: every plan within 1 cm
        r = by[f"solver {solver}"]
        assert r["max_violation_m"] <= 0.0101
        assert abs(r["mean_min_clearance_m"] - ref["mean_min_clearance_m"]) < 0.06
    assert all(v for k, v in res.claims.items() if "unrefined" in k or "solver" in k)


def test_calibration_open_loop_violation_keeps_the_promise_at_p09(out):
    """Reduced calibration study: at the active obstacle constraint of real plans, worlds drawn
    from the env's generative model and rolled on the RK4 plant violate the untightened
    constraint at a rate near 1 - p = 0.1 (car, StaticObstacle-v0, 2 x 2000 samples)."""
    res = run_study("calibration", out, quick=True)
    _files_written(out, "calibration")
    ol = [r for r in res.rows if r["part"] == "open_loop"]
    assert len(ol) == 2
    n = sum(r["samples"] for r in ol)
    rate = sum(r["violation"] * r["samples"] for r in ol) / n
    assert 0.05 <= rate <= 0.13, rate
    assert all(abs(r["mean_offset_std"]) < 1.0 for r in ol)
    cl = [r for r in res.rows if r["part"] == "closed_loop"]
    assert cl and cl[0]["episodes"] == 4


def test_horizon_bus_road_bound_keeps_the_promise_after_the_wind_edge(out):
    """Reduced horizon study: the bus on Crosswind-v1, road bounds active 2-4 s ahead around
    the 9 m/s wind edge; worlds with re-drawn forecast errors on the RK4 plant violate the
    untightened bound near 1 - p = 0.1 (on the -v0 ids, whose forecast ends at 40 steps, the
    same two plans violate it in 0.66-0.81 of the worlds)."""
    res = run_study("horizon", out, quick=True)
    _files_written(out, "horizon")
    road = [r for r in res.rows if r["kind"] == "road"]
    assert len(road) == 2 and all(r["vehicle"] == "bus" for r in road)
    n = sum(r["samples"] for r in road)
    rate = sum(r["violation"] * r["samples"] for r in road) / n
    assert rate <= 0.12, rate


def test_bus_planned_spread_follows_the_plant_across_the_side_force_saturation():
    """Crosswind puts the bus's relative wind angle at C_y's saturation (22 deg); a plan's e_y
    spread along the horizon against the Monte Carlo of the RK4 plant with re-drawn forecast
    errors stays within 0.8-1.3 (with the exact slope at the forecast mean, 1.15-1.62 on this
    seed)."""
    from smpc_gym.studies.horizon import plan_check

    rows = plan_check("Crosswind", "bus", 0.9, 98015, 400)["rows"]
    assert rows
    for r in rows:
        assert 0.8 <= r["spread_ratio_min"] and r["spread_ratio_max"] <= 1.3, r
