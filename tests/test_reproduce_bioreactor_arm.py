"""``pda reproduce bioreactor`` and ``pda reproduce arm``: the files, their structure, and the
chapter's claims (chapter §3)."""

import contextlib
import io
import json

import numpy as np
import pytest

from sensorimotor.cli import main


def reproduce(figure: str, out) -> dict:
    """Run ``pda reproduce FIGURE --json``; returns the printed summary."""
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["reproduce", figure, "--out", str(out), "--no-progress", "--json"]) == 0
    return json.loads(printed.getvalue())


@pytest.fixture(scope="module")
def bioreactor(tmp_path_factory):
    out = tmp_path_factory.mktemp("bioreactor")
    summary = reproduce("bioreactor", out)
    results = json.loads((out / "bioreactor.json").read_text())
    assert summary["approx_feedback"] == results["approx_feedback"]["summary"]
    assert summary["lambda_sweep"] == results["lambda_sweep"]
    return out, results


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    out = tmp_path_factory.mktemp("arm")
    summary = reproduce("arm", out)
    results = json.loads((out / "arm.json").read_text())
    for controller, runs in results["runs"].items():
        for sampling, arms in runs.items():
            for plant, run in arms.items():
                assert summary[controller][sampling][plant]["final_theta"] == run["final_theta"]
    return out, results


def error_percent(run):
    return 100 * (np.array(run["c"]) - np.array(run["target"])) / np.array(run["target"]), np.array(run["t"])


def test_bioreactor_files_and_structure(bioreactor):
    out, r = bioreactor
    for name in ("bioreactor.png", "bioreactor_lambda.png"):
        assert (out / name).stat().st_size > 20_000
    for name in ("perfect_feedback", "approx_feedback", "approx_feedforward"):
        run = r[name]
        n = len(run["t"])
        assert n > 300 and all(len(run[k]) == n and len(run[k][0]) == 2 for k in ("c", "u", "target"))
    p = r["parameters"]
    assert p["gamma_model"] == pytest.approx(0.432) and p["gain"] == 1.0 and p["hold"] == 0.3 and p["field_gain"] == 0.3


def test_bioreactor_sds_removes_the_wrong_models_error(bioreactor):
    _, r = bioreactor
    for phase in ("phase1", "phase2"):
        assert np.abs(r["approx_feedback"]["summary"][phase]["final_error_percent"]).max() < 0.1
        assert np.abs(r["perfect_feedback"]["summary"][phase]["final_error_percent"]).max() < 0.1
        assert np.abs(r["approx_feedforward"]["summary"][phase]["max_error_last_10s_percent"]).min() > 15
    # almost identical to the perfect model once each phase's first 10 s have passed
    (perfect, t), (approx, _) = error_percent(r["perfect_feedback"]), error_percent(r["approx_feedback"])
    settled = (t % 50) >= 10
    assert np.abs(perfect - approx)[settled].max() < 2.5
    # the controls settle on the ideal equilibrium controls
    u, ideal = np.array(r["approx_feedback"]["u"]), np.array(r["approx_feedback"]["ideal_controls"])
    assert np.abs(u - ideal)[(t % 50) >= 40].max() < 1e-3


def test_bioreactor_error_shrinks_as_the_gain_grows(bioreactor):
    s = bioreactor[1]["lambda_sweep"]
    assert s["gain"] == sorted(s["gain"])
    assert np.all(np.diff(s["max_deviation"]) < 0) and np.all(np.diff(s["rms_tracking_error"]) < 0)
    assert s["max_deviation"][-1] * s["gain"][-1] / (s["max_deviation"][0] * s["gain"][0]) > 1  # no faster than 1/λ
    h = bioreactor[1]["hopf"]
    assert h["u"] == pytest.approx(0.829, abs=1e-3)


def test_arm_files_and_structure(arm):
    out, r = arm
    for name in ("arm.png", "arm_poses.png", "arm_lambda.png"):
        assert (out / name).stat().st_size > 20_000
    assert r["theta_d"] == pytest.approx([0.1044, 1.1156, 0.6828])
    for controller in ("sds", "computed_torque"):
        for sampling in ("fast", "slow"):
            for plant in ("nominal", "perturbed"):
                run = r["runs"][controller][sampling][plant]
                assert len(run["theta"]) == len(run["t"]) and len(run["theta"][0]) == 3
                assert run["final_theta"] == run["theta"][-1] and isinstance(run["status"], str)


def test_arm_sds_reaches_and_computed_torque_does_not(arm):
    runs = arm[1]["runs"]
    for plant in ("nominal", "perturbed"):
        sds = runs["sds"]["fast"][plant]
        assert sds["status"] == "reached goal" and sds["end"] < 3.0 and sds["final_angle_error"] < 0.02
        for sampling in ("fast", "slow"):
            ct = runs["computed_torque"][sampling][plant]
            assert ct["status"] == "out of time"
            assert ct["final_angle_error"] > 3 * runs["sds"][sampling][plant]["final_angle_error"]
    assert runs["computed_torque"]["fast"]["perturbed"]["final_angle_error"] > 0.5  # the doubled masses sag
    # the chapter's per-step gain weakens at slow sampling: the perturbed arm then fails to settle
    assert runs["sds_per_step"]["fast"]["perturbed"]["status"] == "reached goal"
    assert runs["sds_per_step"]["slow"]["perturbed"]["status"] != "reached goal"


def test_arm_error_shrinks_like_one_over_lambda(arm):
    s = arm[1]["lambda_sweep"]
    reached = [i for i, st in enumerate(s["status"]) if st == "reached goal"]
    deviation, gain = np.array(s["max_deviation"])[reached], np.array(s["gain"])[reached]
    assert len(reached) >= 4 and np.all(np.diff(deviation) < 0)
    scaled = deviation * gain
    assert scaled.max() / scaled.min() < 1.5  # λ · max ‖θ − θ_ideal‖ is nearly constant


def test_bad_options(capsys):
    assert main(["reproduce", "arm", "--slow", "0.015"]) == 2
    assert "multiple of the step" in capsys.readouterr().err
    assert main(["reproduce", "bioreactor", "--gamma-error", "-2"]) == 2
    assert main(["reproduce", "bioreactor", "--integrator", "leapfrog"]) == 2
