"""Fig. 4 reproduced: behavioural tests of the whole loop, measured on the runs the command makes.

Settled values are judged in the interior (at least 4 pixels from the border) after 3/λ seconds;
expected values come from the geometry of the task and from Proposition 2, not from the runs.
"""

import json
import math

import numpy as np
import pytest
import torch

from pda import PDAController
from pda.checkpoint import load
from sensorimotor.cli import main
from sensorimotor.experiments.fig4 import Fig4Config, run_fig4


@pytest.fixture(scope="module", params=["prewired", "trained", "learnt"])
def fig4(request, tmp_path_factory):
    """The command's outputs with the pre-wired map, a map trained by ``pda train``, and a map
    trained on a self-organised layer (``pda train --stage geometry``, then ``--geometry``)."""
    out = tmp_path_factory.mktemp("fig4")
    fixture = {"trained": "trained_map", "learnt": "learnt_map"}.get(request.param)
    extra = ["--checkpoint", str(request.getfixturevalue(fixture)[0])] if fixture else []
    assert main(["reproduce", "fig4", "--out", str(out), "--no-progress", *extra]) == 0
    data = json.loads((out / "fig4.json").read_text())
    return data, out, (load(extra[1]) if extra else PDAController.prewired()).double()


def arrays(run):
    return np.array(run["t"]), np.array(run["q"]), np.array(run["w"])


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


def test_outputs_have_the_documented_structure(fig4):
    data, out, _ = fig4
    assert (out / "fig4.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(data["additive"]["params"]) >= {"b", "v", "lambda"}
    assert set(data["multiplicative"]["params"]) >= {"alpha", "v", "lambda"}
    assert set(data["inhomogeneous"]["params"]) >= {"start", "goal", "lambda"}
    assert set(data["additive"]["runs"]) == set(data["multiplicative"]["runs"]) == {"uncompensated", "compensated"}
    assert set(data["inhomogeneous"]["runs"]) == {"unperturbed", "uncompensated", "compensated"}
    runs = [r for p in ("additive", "multiplicative", "inhomogeneous") for r in data[p]["runs"].values()]
    runs += [e["run"] for e in data["inhomogeneous"]["lambda_sweep"]]
    for run in runs:
        t, q, w = arrays(run)
        assert q.shape == (len(t), 2) and w.shape == (len(t), 2) and isinstance(run["status"], str)
        assert np.all(np.abs(q[:-1]) <= 1.0)  # state-space coordinates; only an exit point lies outside


def predicted_headings(net, q, v, plant_velocity):
    """The heading of each period from the network queried on its own: ``q̇ = f(Φ(q_k, v))`` held."""
    u = net.direction_command(torch.tensor(q), torch.tensor(v).expand(len(q), 2)).numpy()
    qdot = plant_velocity(u)
    return np.degrees(np.arctan2(qdot[:, 1], qdot[:, 0]))


def test_additive_perturbation(fig4):
    data, _, net = fig4
    p = data["additive"]["params"]
    b, v, gain = np.array(p["b"]), np.array(p["v"]), p["lambda"]
    un, co = data["additive"]["runs"]["uncompensated"], data["additive"]["runs"]["compensated"]
    _, q_un, _ = arrays(un)
    inside = interior(q_un[:-1])
    # q̇ = Φ(q, v) + b: the angle |b| and the commanded speed dictate, period by period
    predicted = predicted_headings(net, q_un[:-1][inside], v[None], lambda u: u + b)
    assert np.abs(headings(q_un)[inside] - predicted).max() < 0.01
    tilt = math.degrees(math.atan2(b[1], v[0]))
    if data["config"]["checkpoint"] is None:  # the ideal map commands exactly v: the tilt is atan(|b| / |v|)
        assert np.abs(predicted - tilt).max() < 1.0
    else:  # a learnt map commands v up to its small gain and direction errors
        assert abs(headings(q_un)[inside].mean() - tilt) < 2.5
    assert un["status"] == "left the state space" and q_un[-1, 1] > 1.0  # out through the north side
    _, q_co, w_co = arrays(co)
    assert abs(headings(q_co)[0] - headings(q_un)[0]) < 1e-6  # it starts at the same angle ...
    mask = settled_mask(co, gain)
    assert mask.sum() > 20
    assert abs(headings(q_co)[mask].mean()) < 3.0  # ... and settles west → east
    w = w_co[:-1][mask].mean(axis=0)
    assert np.linalg.norm(w + b) < 0.15 * np.linalg.norm(b)  # w → −b


def test_multiplicative_perturbation(fig4):
    data, _, _ = fig4
    p = data["multiplicative"]["params"]
    alpha, v, gain = p["alpha"], np.array(p["v"]), p["lambda"]
    un, co = data["multiplicative"]["runs"]["uncompensated"], data["multiplicative"]["runs"]["compensated"]
    _, q_un, _ = arrays(un)
    assert abs(headings(q_un)[interior(q_un[:-1])].mean() - math.degrees(alpha)) < 2.0
    _, q_co, w_co = arrays(co)
    mask = settled_mask(co, gain)
    assert mask.sum() > 20 and abs(headings(q_co)[mask].mean()) < 3.0
    ideal = (np.linalg.inv(rotation(alpha)) - np.eye(2)) @ v  # (F⁻¹ − E) v
    w = w_co[:-1][mask].mean(axis=0)
    assert np.linalg.norm(w - ideal) < 0.15 * np.linalg.norm(ideal)


def signed_deviation(q, start, goal):
    d = (goal - start) / np.linalg.norm(goal - start)
    r = q - start
    return d[0] * r[:, 1] - d[1] * r[:, 0]


def test_inhomogeneous_perturbation_and_overcompensation(fig4):
    data, _, _ = fig4
    p = data["inhomogeneous"]
    start, goal = np.array(p["params"]["start"]), np.array(p["params"]["goal"])
    runs = p["runs"]
    for name in ("unperturbed", "compensated"):
        assert runs[name]["status"] == "reached goal"
        assert np.linalg.norm(np.array(runs[name]["q"])[-1] - goal) <= 0.05 + 1e-9

    def over(run):
        dev = signed_deviation(np.array(run["q"]), start, goal)
        peak = int(dev.argmax())
        return dev[peak], -dev[peak:].min()

    left, right = over(runs["compensated"])
    assert left > 0.1 and right > 0.02  # above the path first, then below it near the end
    assert over(runs["uncompensated"])[1] < 0.005  # without compensation it never crosses
    sweep = sorted(p["lambda_sweep"], key=lambda e: e["lambda"])
    crossings = [over(e["run"])[1] for e in sweep]
    assert all(a > b for a, b in zip(crossings, crossings[1:])), crossings  # shrinks as λ grows


@pytest.fixture(scope="module")
def analytic():
    config = Fig4Config(model="analytic", period=0.005)
    config.inhomogeneous.sweep = [4.0, 8.0, 16.0, 32.0]
    return run_fig4(config)[0]


def test_proposition_2_limits_with_the_analytic_model(analytic):
    for panel in ("additive", "multiplicative"):
        p = analytic[panel]["params"]
        v = np.array(p["v"])
        ideal = -np.array(p["b"]) if panel == "additive" else (np.linalg.inv(rotation(p["alpha"])) - np.eye(2)) @ v
        _, q, w = arrays(analytic[panel]["runs"]["compensated"])
        last = w[interior(q)][-1]  # the last interior sample, 5.8/λ seconds in
        assert np.linalg.norm(last - ideal) < 0.01 * np.linalg.norm(ideal), (panel, last, ideal)


def test_tracking_error_shrinks_like_one_over_lambda(analytic):
    p = analytic["inhomogeneous"]
    goal, speed = np.array(p["params"]["goal"]), p["params"]["speed"]
    start = np.array(p["params"]["start"])
    lam, sup, rms, dev = [], [], [], []
    for e in p["lambda_sweep"]:
        t, q, _ = arrays(e["run"])
        d = goal - q[:-1]
        z = np.diff(q, axis=0) / np.diff(t)[:, None] - speed * d / np.linalg.norm(d, axis=1, keepdims=True)
        z = np.linalg.norm(z, axis=1)  # z = q̇ − v(q)
        lam.append(e["lambda"])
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
    assert (
        main(["reproduce", "fig4", "--out", str(tmp_path), "--model", "analytic", "--lambda", "0.2", "--no-progress"])
        == 0
    )
    data = json.loads((tmp_path / "fig4.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert data["additive"]["summary"]["w_settled"] is None
    assert data["additive"]["summary"]["compensated_settled_heading_deg"] is None
    assert "nan" in capsys.readouterr().out  # the table says so
