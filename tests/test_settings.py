"""PlannerSettings refuses every out-of-range field where it is built, and SMPCPlanner refuses
arguments of the wrong kind, whoever builds them (agent, study, or a user of the planner)."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from smpc_gym.planning import PlannerSettings, QPWeights, SMPCPlanner
from smpc_gym.vehicle import VEHICLE_PRESETS

NOT_PSD = np.diag([1e-4] * 5 + [-1e-4]).tolist()
ASYMMETRIC = (np.eye(6) + np.triu(np.ones((6, 6)), 1)).tolist()

# (field, bad value, what the message must say): at least one refused value per field
BAD = [
    ("horizon", 1, "horizon must be an integer in [2, 400]"),
    ("horizon", 40.5, "horizon must be an integer"),
    ("horizon", "80", "horizon must be an integer"),
    ("p", 1.0, "risk parameter p must be in [0.5, 1)"),
    ("p", 0.4, "risk parameter p must be in [0.5, 1)"),
    ("form", "cubic", "form must be one of ['linear', 'quadratic']"),
    ("model", "nonlinear", "model must be one of"),
    ("linearisation", "mean", "linearisation must be one of"),
    ("feedback", "no", "feedback must be True or False"),
    ("wind_aware", 1, "wind_aware must be True or False"),
    ("forecast_correlation", None, "forecast_correlation must be True or False"),
    ("noise_scale", -0.5, "noise_scale must be a finite number >= 0"),
    ("noise_scale", float("inf"), "noise_scale must be a finite number >= 0"),
    ("sigma_w", NOT_PSD, "sigma_w must be None or a finite symmetric positive semidefinite "
                         "6x6 matrix, got smallest eigenvalue -0.0001"),
    ("sigma_w", ASYMMETRIC, "sigma_w must be None or a finite symmetric positive "
                            "semidefinite 6x6 matrix, got an asymmetric matrix"),
    ("sigma_w", [[1.0, 0.0], [0.0, 1.0]], "got shape (2, 2)"),
    ("sigma_w", [[float("nan")] * 6] * 6, "got a NaN or inf entry"),
    ("bias_correction", "yes", "bias_correction must be True or False"),
    ("iterations", 0, "iterations must be an integer >= 1"),
    ("sh_max_iterations", 0, "sh_max_iterations must be an integer >= 1"),
    ("sh_tolerance", -3, "sh_tolerance must be a distance > 0 (m), got -3"),
    ("a_lat_max", -1, "a_lat_max must be a positive acceleration (m/s^2), got -1"),
    ("a_lat_max", float("nan"), "a_lat_max must be a positive acceleration"),
    ("ellipse_stretch", 1.0, "ellipse_stretch must be in [1.05, 10], got 1.0"),
    ("heading_margin", -0.1, "heading_margin must be in [0, 0.5] rad"),
    ("theta_min_deg", 400, "theta_min_deg must be in (0, 90) degrees, got 400"),
    ("theta_min_deg", 0, "theta_min_deg must be in (0, 90) degrees"),
    ("weights", {"q": (1.0,) * 6}, "weights must be a QPWeights"),
    ("weights", QPWeights(q=(1.0,) * 5), "weights.q must be 6 finite numbers >= 0"),
    ("weights", QPWeights(r=(-1.0, 0.1)), "weights.r must be 2 finite numbers >= 0"),
    ("weights", QPWeights(rd=(1.0, float("nan"))), "weights.rd must be 2 finite numbers >= 0"),
    ("weights", QPWeights(q_terminal=-1.0), "weights.q_terminal must be a finite number >= 0"),
    ("weights", QPWeights(slack_linear=0.0), "weights.slack_linear must be a finite penalty > 0"),
    ("weights", QPWeights(slack_quadratic=-1.0), "weights.slack_quadratic must be a finite "
                                                 "penalty > 0"),
    ("solver", "gurobi", "solver must be one of"),
    ("exact_eps", 0.0, "exact_eps must be a tolerance in [1e-9, 0.1]"),
    ("eps", 1.0, "eps must be a tolerance in [1e-9, 0.1], got 1.0"),
    ("sh_eps", True, "sh_eps must be a tolerance in [1e-9, 0.1], got True"),
    ("max_iter", 5, "max_iter must be an integer >= 10"),
    ("receding_max_iter", 0, "receding_max_iter must be an integer >= 1"),
    ("refine_tolerance", 0.0, "refine_tolerance must be in (0, slack_tolerance = 0.05] (m)"),
    ("refine_tolerance", 0.1, "refine_tolerance must be in (0, slack_tolerance = 0.05]"),
    ("refine_max_iter", -1, "refine_max_iter must be an integer >= 0"),
    ("hybrid_skip_below", 1.0, "hybrid_skip_below must be a success rate in [0, 1), got 1.0"),
    ("hybrid_skip_below", -0.1, "hybrid_skip_below must be a success rate in [0, 1)"),
    ("slack_tolerance", 0.0, "slack_tolerance must be a distance > 0 (m)"),
    ("fallback", ("lower_p", "stop"), "fallback must be a tuple of 'lower_p' / 'brake', got "
                                      "('lower_p', 'stop')"),
    ("fallback", "brake", "fallback must be a tuple of 'lower_p' / 'brake', got 'brake'"),
    ("fallback_ps", (0.3,), "fallback_ps must be a non-empty tuple of risk levels in [0.5, 1)"),
    ("fallback_ps", (), "fallback_ps must be a non-empty tuple of risk levels"),
    ("traffic", "on", "traffic must be True or False"),
    ("time_gap", 6.0, "time_gap must be in [0, 5] s, got 6.0"),
]


@pytest.mark.parametrize("name,value,message", BAD, ids=[f"{b[0]}={b[1]!r}"[:40] for b in BAD])
def test_an_out_of_range_field_is_refused_naming_it(name, value, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        PlannerSettings(**{name: value})


def test_every_field_has_a_refused_value():
    assert {f.name for f in dataclasses.fields(PlannerSettings)} == {b[0] for b in BAD}


def test_the_defaults_and_edges_of_each_range_are_accepted():
    PlannerSettings()
    PlannerSettings(horizon=2, p=0.5, noise_scale=0.0, sigma_w=np.eye(6).tolist(),
                    theta_min_deg=89.9, ellipse_stretch=10.0, heading_margin=0.0,
                    refine_tolerance=0.05, refine_max_iter=0, fallback=(), fallback_ps=(0.5,),
                    time_gap=0.0, eps=1e-9, weights=QPWeights(r=(0.0, 0.0)),
                    hybrid_skip_below=0.0)


def test_yaml_lists_and_whole_floats_become_the_field_types():
    s = PlannerSettings(horizon=40.0, fallback=["brake"], fallback_ps=[0.6],
                        sigma_w=np.eye(6).tolist())
    assert s.horizon == 40 and isinstance(s.horizon, int)
    assert s.fallback == ("brake",) and s.fallback_ps == (0.6,)
    assert isinstance(s.sigma_w, tuple) and all(isinstance(r, tuple) for r in s.sigma_w)
    hash(s)  # frozen and made of tuples


def test_replace_checks_again():
    with pytest.raises(ValueError, match="a_lat_max must be a positive"):
        dataclasses.replace(PlannerSettings(), a_lat_max=0.0)


@pytest.mark.parametrize("args,message", [
    (("car", 0.05, PlannerSettings()), "params must be a VehicleParams"),
    ((None, 0.05, PlannerSettings()), "params must be a VehicleParams"),
    ((VEHICLE_PRESETS["car"], 0.05, {"horizon": 20}), "settings must be a PlannerSettings, "
                                                       "got dict"),
    ((VEHICLE_PRESETS["car"], 0.0, PlannerSettings()), "dt must be a control step in "
                                                       "[0.005, 0.5] s"),
    ((VEHICLE_PRESETS["car"], float("nan"), PlannerSettings()), "dt must be a control step"),
    ((VEHICLE_PRESETS["car"], "0.05", PlannerSettings()), "dt must be a control step"),
    ((VEHICLE_PRESETS["car"], 0.05, PlannerSettings(), 0), "n_obstacles must be an integer "
                                                          "in [1, 64]"),
    ((VEHICLE_PRESETS["car"], 0.05, PlannerSettings(), 2.5), "n_obstacles must be an integer"),
])
def test_the_planner_refuses_arguments_of_the_wrong_kind(args, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        SMPCPlanner(*args)


def test_a_scenarios_lane_choice_defaults_to_its_traffic_flag_and_is_checked():
    from smpc_gym.envs.config import HIGHWAY, STATIC_OBSTACLE

    assert HIGHWAY.chooses_lanes() and not STATIC_OBSTACLE.chooses_lanes()
    assert STATIC_OBSTACLE.replace(lane_choice=True).chooses_lanes()
    assert not HIGHWAY.replace(lane_choice=False).chooses_lanes()
    # where the scene leaves it open, an agent's own traffic rules decide
    assert STATIC_OBSTACLE.chooses_lanes(True) and not HIGHWAY.chooses_lanes(False)
    assert not HIGHWAY.replace(lane_choice=False).chooses_lanes(True)
    for bad in ("yes", 1):
        with pytest.raises(ValueError, match="lane_choice must be True, False or None"):
            STATIC_OBSTACLE.replace(lane_choice=bad)
