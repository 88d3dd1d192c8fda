"""Fig. 4 reproduced: behavioural tests of the whole loop, measured on the runs the command makes.

Settled values are judged in the interior (at least 4 pixels from the border) after 3/λ seconds;
expected values come from the geometry of the task and from Proposition 2, not from the runs.
"""

import dataclasses
import json
import math

import numpy as np
import pytest
import torch
from matplotlib.figure import Figure

import sensorimotor.experiments.fig4 as experiment
from pda import PDAController, Status
from pda.checkpoint import load
from sensorimotor.cli import main
from sensorimotor.experiments.fig4 import Fig4Config, Fig4Result, run_fig4
from sensorimotor.loop import Run


def command(argv: list[str]) -> Fig4Result:
    """Run ``pda reproduce fig4 ARGV``; returns the result the command printed and wrote."""
    kept: list[Fig4Result] = []

    def keep(*args, **kwargs) -> Fig4Result:
        kept.append(run_fig4(*args, **kwargs))
        return kept[-1]

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(experiment, "run_fig4", keep)
        assert main(["reproduce", "fig4", *argv]) == 0
    return kept[0]


@pytest.fixture(scope="module", params=["prewired", "trained", "learnt"])
def fig4(request, tmp_path_factory):
    """The command's result and outputs with the pre-wired map, a map trained by ``pda train``, and a
    map trained on a self-organised layer (``pda train --stage geometry``, then ``--geometry``)."""
    out = tmp_path_factory.mktemp("fig4")
    fixture = {"trained": "trained_map", "learnt": "learnt_map"}.get(request.param)
    extra = ["--checkpoint", str(request.getfixturevalue(fixture)[0])] if fixture else []
    result = command(["--out", str(out), "--no-progress", *extra])
    return result, out, (load(extra[1]) if extra else PDAController.prewired()).double()


def arrays(run: Run):
    return run.t.numpy(), run.q[:, 0].numpy(), run.w[:, 0].numpy()


def headings(q):
    d = np.diff(q, axis=0)
    return np.degrees(np.arctan2(d[:, 1], d[:, 0]))


def interior(q):
    return np.abs(q).max(axis=1) <= 0.6


def settled_mask(run, gain):
    t, q, _ = arrays(run)
    return interior(q[:-1]) & (t[:-1] >= 3.0 / gain)


def rotation(alpha):
    return np.array([[math.cos(alpha), -math.sin(alpha)], [math.sin(alpha), math.cos(alpha)]])


TRACKING = {
    "summary": [
        "compensated_initial_heading_deg", "compensated_settled_heading_deg", "settled_samples", "status",
        "uncompensated_heading_deg", "w_ideal", "w_relative_error", "w_settled",
    ],
    "runs": ["compensated", "uncompensated"],
}  # fmt: skip
SCHEMA = {  # the documented structure of fig4.json: each panel's parts and their keys
    "additive": {"params": ["b", "lambda", "start", "v"], **TRACKING},
    "multiplicative": {"params": ["alpha", "lambda", "start", "v"], **TRACKING},
    "inhomogeneous": {
        "params": ["goal", "lambda", "peak", "speed", "start"],
        "summary": ["compensated", "uncompensated", "unperturbed"],
        "runs": ["compensated", "uncompensated", "unperturbed"],
    },
}


def test_outputs_have_the_documented_structure(fig4):
    result, out, _ = fig4
    assert (out / "fig4.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((out / "fig4.json").read_text())
    assert data == result.to_dict()  # the record round-trips through JSON unchanged
    *_, config = data.values()
    assert list(data) == [*SCHEMA, "config"] and config == dataclasses.asdict(result.config)
    schema = {k: {part: sorted(v) for part, v in panel.items() if isinstance(v, dict)} for k, panel in data.items()}
    assert {k: schema[k] for k in SCHEMA} == SCHEMA
    inh = result.inhomogeneous
    assert [r.gain for r in inh.sweep] == inh.settings.sweep
    runs = [run for p in (result.additive, result.multiplicative) for run in (p.uncompensated, p.compensated)]
    runs += [r.run for r in (*inh.named().values(), *inh.sweep)]
    for run in runs:
        t, q, w = arrays(run)
        assert q.shape == (len(t), 2) and w.shape == (len(t), 2) and isinstance(run.status[0], Status)
        assert np.all(np.abs(q[:-1]) <= 1.0)  # state-space coordinates; only an exit point lies outside


def test_result_pictures_and_table(fig4):
    result, out, _ = fig4
    figures = result.figures()
    assert all(isinstance(fig, Figure) for fig in figures.values())
    assert sorted(figures) == sorted(path.name for path in out.glob("*.png")) == ["fig4.png", "fig4_lambda.png"]
    text = result.table()
    inh = result.inhomogeneous
    for name, r in [*inh.named().items(), *((f"λ = {r.gain:g}", r) for r in inh.sweep)]:
        assert f"{name:17s} {r.summary.status:14s}" in text
    assert f"uncompensated plant: {result.additive.uncompensated.status[0]}" in text


def predicted_headings(net, q, v, plant_velocity):
    """The heading of each period from the network queried on its own: ``q̇ = f(Φ(q_k, v))`` held."""
    u = net.direction_command(torch.tensor(q), torch.tensor(v).expand(len(q), 2)).numpy()
    qdot = plant_velocity(u)
    return np.degrees(np.arctan2(qdot[:, 1], qdot[:, 0]))


def test_additive_perturbation(fig4):
    result, _, net = fig4
    panel = result.additive
    b, v, gain = np.array(panel.settings.b), np.array(panel.settings.v), panel.settings.gain
    _, q_un, _ = arrays(panel.uncompensated)
    inside = interior(q_un[:-1])
    # q̇ = Φ(q, v) + b: the angle |b| and the commanded speed dictate, period by period
    predicted = predicted_headings(net, q_un[:-1][inside], v[None], lambda u: u + b)
    assert np.abs(headings(q_un)[inside] - predicted).max() < 0.01
    tilt = math.degrees(math.atan2(b[1], v[0]))
    if result.config.checkpoint is None:  # the ideal map commands exactly v: the tilt is atan(|b| / |v|)
        assert np.abs(predicted - tilt).max() < 1.0
    else:  # a learnt map commands v up to its small gain and direction errors
        assert abs(headings(q_un)[inside].mean() - tilt) < 2.5
    assert panel.uncompensated.status == [Status.LEFT] and q_un[-1, 1] > 1.0  # out through the north side
    _, q_co, w_co = arrays(panel.compensated)
    assert abs(headings(q_co)[0] - headings(q_un)[0]) < 1e-6  # it starts at the same angle ...
    mask = settled_mask(panel.compensated, gain)
    assert mask.sum() > 20
    assert abs(headings(q_co)[mask].mean()) < 3.0  # ... and settles west → east
    w = w_co[:-1][mask].mean(axis=0)
    assert np.linalg.norm(w + b) < 0.15 * np.linalg.norm(b)  # w → −b


def test_multiplicative_perturbation(fig4):
    panel = fig4[0].multiplicative
    alpha, v, gain = panel.settings.alpha, np.array(panel.settings.v), panel.settings.gain
    _, q_un, _ = arrays(panel.uncompensated)
    assert abs(headings(q_un)[interior(q_un[:-1])].mean() - math.degrees(alpha)) < 2.0
    _, q_co, w_co = arrays(panel.compensated)
    mask = settled_mask(panel.compensated, gain)
    assert mask.sum() > 20 and abs(headings(q_co)[mask].mean()) < 3.0
    ideal = (np.linalg.inv(rotation(alpha)) - np.eye(2)) @ v  # (F⁻¹ − E) v
    w = w_co[:-1][mask].mean(axis=0)
    assert np.linalg.norm(w - ideal) < 0.15 * np.linalg.norm(ideal)


def signed_deviation(q, start, goal):
    d = (goal - start) / np.linalg.norm(goal - start)
    r = q - start
    return d[0] * r[:, 1] - d[1] * r[:, 0]


def test_inhomogeneous_perturbation_and_overcompensation(fig4):
    p = fig4[0].inhomogeneous
    start, goal = np.array(p.settings.start), np.array(p.settings.goal)
    for r in (p.unperturbed, p.compensated):
        assert r.run.status == [Status.REACHED]
        assert np.linalg.norm(arrays(r.run)[1][-1] - goal) <= 0.05 + 1e-9

    def over(run):
        dev = signed_deviation(arrays(run)[1], start, goal)
        peak = int(dev.argmax())
        return dev[peak], -dev[peak:].min()

    left, right = over(p.compensated.run)
    assert left > 0.1 and right > 0.02  # above the path first, then below it near the end
    assert over(p.uncompensated.run)[1] < 0.005  # without compensation it never crosses
    crossings = [over(r.run)[1] for r in sorted(p.sweep, key=lambda r: r.gain)]
    assert all(a > b for a, b in zip(crossings, crossings[1:])), crossings  # shrinks as λ grows


@pytest.fixture(scope="module")
def analytic():
    config = Fig4Config(model="analytic", period=0.005)
    config.inhomogeneous.sweep = [4.0, 8.0, 16.0, 32.0]
    return run_fig4(config)


def test_proposition_2_limits_with_the_analytic_model(analytic):
    m = analytic.multiplicative.settings
    ideals = {
        "additive": (analytic.additive, -np.array(analytic.additive.settings.b)),
        "multiplicative": (analytic.multiplicative, (np.linalg.inv(rotation(m.alpha)) - np.eye(2)) @ np.array(m.v)),
    }
    for name, (panel, ideal) in ideals.items():
        _, q, w = arrays(panel.compensated)
        last = w[interior(q)][-1]  # the last interior sample, 5.8/λ seconds in
        assert np.linalg.norm(last - ideal) < 0.01 * np.linalg.norm(ideal), (name, last, ideal)


def test_tracking_error_shrinks_like_one_over_lambda(analytic):
    p = analytic.inhomogeneous
    goal, speed, start = np.array(p.settings.goal), p.settings.speed, np.array(p.settings.start)
    lam, sup, rms, dev = [], [], [], []
    for e in p.sweep:
        t, q, _ = arrays(e.run)
        d = goal - q[:-1]
        z = np.diff(q, axis=0) / np.diff(t)[:, None] - speed * d / np.linalg.norm(d, axis=1, keepdims=True)
        z = np.linalg.norm(z, axis=1)  # z = q̇ − v(q)
        lam.append(e.gain)
        sup.append(z.max())
        rms.append(np.sqrt((z**2).mean()))
        dev.append(np.abs(signed_deviation(q, start, goal)).max())

    def slope(y):
        return np.polyfit(np.log(lam), np.log(y), 1)[0]

    assert -1.25 < slope(rms) < -0.8 and -1.25 < slope(dev) < -0.8, (slope(rms), slope(dev))
    # sup ‖z‖ is reached near the centre, where the perturbation is only semi-sign-proper (Λ = 0)
    assert -1.2 < slope(sup) < -0.6, slope(sup)


def test_cli_table_and_errors(tmp_path, capsys):
    assert main(["reproduce", "fig9", "--out", str(tmp_path)]) == 2
    assert "invalid choice" in capsys.readouterr().err
    assert main(["reproduce", "fig4", "--out", str(tmp_path), "--dt", "-1"]) == 2
    assert "--dt must lie" in capsys.readouterr().err
    assert main(["reproduce", "fig4", "--out", str(tmp_path), "--checkpoint", str(tmp_path / "none.pt")]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_nothing_settled_is_null_in_valid_json(tmp_path, capsys):
    # 3/λ = 15 s is longer than the runs: no settled samples, so no settled values to report
    result = command(["--out", str(tmp_path), "--model", "analytic", "--lambda", "0.2", "--no-progress"])
    data = json.loads((tmp_path / "fig4.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert data == result.to_dict()
    summary = result.additive.summary
    assert (
        summary.w_settled is None and summary.compensated_settled_heading_deg is None and summary.settled_samples == 0
    )
    printed = capsys.readouterr().out
    assert "nan" in printed and printed.startswith(result.table())  # the table says so
