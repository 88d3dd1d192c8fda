"""``pda reproduce bioreactor`` and ``pda reproduce arm``: the files, their structure, and the
chapter's claims (chapter §3)."""

import contextlib
import io
import itertools
import json

import numpy as np
import pytest
from matplotlib.figure import Figure

from pda import Status
from sensorimotor.cli import main
from sensorimotor.experiments import Result, arm, bioreactor


@contextlib.contextmanager
def results_of(module, name: str):
    """What ``module.name`` returns while the block runs (the command's own results)."""
    run, kept = getattr(module, name), []

    def keep(*args, **kwargs):
        kept.append(run(*args, **kwargs))
        return kept[-1]

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(module, name, keep)
        yield kept


def reproduce(figure: str, out) -> tuple[Result, dict]:
    """Run ``pda reproduce FIGURE --json``; returns the command's result and the printed summary."""
    module, printed = {"bioreactor": bioreactor, "arm": arm}[figure], io.StringIO()
    with results_of(module, f"run_{figure}") as kept, contextlib.redirect_stdout(printed):
        assert main(["reproduce", figure, "--out", str(out), "--no-progress", "--json"]) == 0
    return kept[0], json.loads(printed.getvalue())


@pytest.fixture(scope="module")
def bioreactor_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("bioreactor")
    return (out, *reproduce("bioreactor", out))


@pytest.fixture(scope="module")
def arm_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("arm")
    return (out, *reproduce("arm", out))


@pytest.mark.parametrize("name", ["bioreactor", "arm"])
def test_the_command_writes_and_prints_the_results_record(name, request):
    out, result, summary = request.getfixturevalue(f"{name}_result")
    assert summary == result.summary()  # --json prints the summaries
    data = json.loads((out / f"{name}.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert data == result.to_dict()  # the record round-trips through JSON unchanged
    figures = result.figures()
    assert all(isinstance(fig, Figure) for fig in figures.values()) and len(figures) == 3
    assert sorted(figures) == sorted(path.name for path in out.glob("*.png"))
    for path in out.glob("*.png"):
        assert path.stat().st_size > 20_000


def error_percent(run: bioreactor.BioreactorRun):
    return 100 * (run.c - run.target) / run.target, run.t


def test_bioreactor_structure_and_table(bioreactor_result):
    _, r, _ = bioreactor_result
    assert [run.name for run in r.runs()] == list(bioreactor.RUNS)
    text = r.table()
    for run in r.runs():
        n = len(run.t)
        assert n > 300 and all(x.shape == (n, 2) for x in (run.c, run.u, run.target, run.ideal_controls))
        assert len(run.phases) == 2 and text.count(run.label) == 2  # a row per phase
    assert all(f"λ={g:g}: " in text for g in r.sweep.gain)
    p = r.config
    assert p.gamma_model == pytest.approx(0.432) and p.gain == 1.0 and p.hold == 0.3 and p.field_gain == 0.3


def test_bioreactor_sds_removes_the_wrong_models_error(bioreactor_result):
    r = bioreactor_result[1]
    for perfect, approx, feedforward in zip(r.perfect_feedback.phases, r.approx_feedback.phases,
                                            r.approx_feedforward.phases):  # fmt: skip
        assert np.abs(approx.final_error_percent).max() < 0.1
        assert np.abs(perfect.final_error_percent).max() < 0.1
        assert np.abs(feedforward.max_error_last_10s_percent).min() > 15
    # almost identical to the perfect model once each phase's first 10 s have passed
    (perfect, t), (approx, _) = error_percent(r.perfect_feedback), error_percent(r.approx_feedback)
    settled = (t % 50) >= 10
    assert np.abs(perfect - approx)[settled].max() < 2.5
    # the controls settle on the ideal equilibrium controls
    u, ideal = r.approx_feedback.u, r.approx_feedback.ideal_controls
    assert np.abs(u - ideal)[(t % 50) >= 40].max() < 1e-3


def test_bioreactor_error_shrinks_as_the_gain_grows(bioreactor_result):
    r = bioreactor_result[1]
    s = r.sweep
    assert s.gain == sorted(s.gain)
    assert np.all(np.diff(s.max_deviation) < 0) and np.all(np.diff(s.rms_tracking_error) < 0)
    assert s.max_deviation[-1] * s.gain[-1] / (s.max_deviation[0] * s.gain[0]) > 1  # no faster than 1/λ
    assert r.hopf.u == pytest.approx(0.829, abs=1e-3)


def test_bioreactor_open_loop_in_the_record(bioreactor_result):
    out, r, summary = bioreactor_result
    stable, oscillating = r.open_loop
    assert stable.stable and stable.settles and not oscillating.stable and oscillating.limit_cycle
    assert summary["open_loop"][1]["period"] == oscillating.oscillation.period
    assert summary["open_loop"][1]["amplitude"] == oscillating.oscillation.amplitude
    assert (out / "bioreactor_open_loop.png").exists() and "limit cycle" in r.table()
    # the held controls are the set points' equilibrium controls, the phase-1 runs' ideal controls
    np.testing.assert_allclose(stable.controls, r.perfect_feedback.ideal_controls[1], rtol=1e-12)


def test_the_readings_options_reach_the_configs(monkeypatch):
    seen = []

    def stop(config, **kwargs):
        seen.append(config)
        raise ValueError("stopped before running")

    monkeypatch.setattr(bioreactor, "run_bioreactor", stop)
    monkeypatch.setattr(arm, "run_arm", stop)
    assert main(["reproduce", "bioreactor", "--per-step", "--no-progress"]) == 2
    assert main(["reproduce", "arm", "--inertia", "printed", "--literal-gains", "--no-progress"]) == 2
    assert main(["reproduce", "arm", "--no-progress"]) == 2
    per_step, literal, default = seen
    assert per_step.per_step and per_step.effective_gain == pytest.approx(1 / 0.3)
    assert (literal.inertia, literal.position_gain, literal.acceleration_gain) == ("printed", 8.0, 1.0)
    assert (default.inertia, default.position_gain, default.acceleration_gain) == ("lagrangian", 2.0, 8.0)


def test_arm_structure_and_table(arm_result):
    _, r, _ = arm_result
    assert r.config.theta_d == pytest.approx([0.1044, 1.1156, 0.6828])
    keys = [(run.controller, run.sampling, run.arm) for run in r.runs]
    assert keys == list(itertools.product(arm.CONTROLLERS, arm.SAMPLINGS, arm.ARMS))
    text = r.table()
    for run in r.runs:
        assert run.theta.shape == (len(run.t), 3) and isinstance(run.status, Status)
        assert f"{run.label:20s} {run.sampling:9s} {run.arm:10s} {run.status:15s}" in text
    assert r.sweep is not None and r.sweep.gain == list(arm.SWEEP)


def test_arm_sds_reaches_and_computed_torque_does_not(arm_result):
    r = arm_result[1]
    for plant in arm.ARMS:
        sds = r.run("sds", "fast", plant)
        assert sds.status == Status.REACHED and sds.end < 3.0 and sds.final_angle_error < 0.02
        for sampling in arm.SAMPLINGS:
            ct = r.run("computed_torque", sampling, plant)
            assert ct.status == Status.OUT_OF_TIME
            assert ct.final_angle_error > 3 * r.run("sds", sampling, plant).final_angle_error
    assert r.run("computed_torque", "fast", "perturbed").final_angle_error > 0.5  # the doubled masses sag
    # the chapter's per-step gain weakens at slow sampling: the perturbed arm then fails to settle
    assert r.run("sds_per_step", "fast", "perturbed").status == Status.REACHED
    assert r.run("sds_per_step", "slow", "perturbed").status != Status.REACHED
    with pytest.raises(KeyError, match="no run of 'sds' with 'medium' sampling"):
        r.run("sds", "medium", "nominal")


def test_arm_error_shrinks_like_one_over_lambda(arm_result):
    s = arm_result[1].sweep
    reached = [i for i, st in enumerate(s.status) if st == Status.REACHED]
    deviation, gain = np.array(s.max_deviation)[reached], np.array(s.gain)[reached]
    assert len(reached) >= 4 and np.all(np.diff(deviation) < 0)
    scaled = deviation * gain
    assert scaled.max() / scaled.min() < 1.5  # λ · max ‖θ − θ_ideal‖ is nearly constant


def test_bad_options(capsys):
    assert main(["reproduce", "arm", "--slow", "0.015"]) == 2
    assert "multiple of the step" in capsys.readouterr().err
    assert main(["reproduce", "bioreactor", "--gamma-error", "-2"]) == 2
    assert main(["reproduce", "bioreactor", "--integrator", "leapfrog"]) == 2
    assert main(["reproduce", "arm", "--inertia", "printed", "--plant", "mujoco"]) == 2
    assert "printed inertia needs plant='lagrangian'" in capsys.readouterr().err
