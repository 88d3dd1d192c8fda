"""The claims frame: the registry, the gathered result, and ``pda reproduce claims``."""

import importlib
import json
import sys
import types
from dataclasses import dataclass

import pytest
from matplotlib.figure import Figure

from sensorimotor.cli import main
from sensorimotor.experiments import claims
from sensorimotor.experiments.claims import ClaimResult, ClaimsResult, Verdict, run_claims


@dataclass
class _Fake(ClaimResult):
    key = "fake"
    statement = "the error halves when the gain doubles"
    source = "000 §0"
    ratio: float

    @property
    def verdict(self) -> Verdict:
        return Verdict.REPRODUCED if abs(self.ratio - 0.5) < 0.05 else Verdict.NOT

    @property
    def outcome(self) -> str:
        return f"the error fell by {self.ratio:.2f}"

    def to_dict(self):
        return {"ratio": self.ratio}

    def figures(self):
        fig = Figure()
        ax = fig.subplots()
        ax.plot([0, 1], [1, self.ratio])
        ax.set(xlabel="gain doublings", ylabel="error")
        return {"fake_ratio.png": fig}

    def table(self):
        return f"ratio {self.ratio:.3f}"


@pytest.fixture
def fake(monkeypatch):
    """A claim ``fake`` registered for the test, whose reproduce returns ratio 0.5."""
    module = types.ModuleType("sensorimotor.experiments.claims.fake")
    module.reproduce = lambda config=None, *, progress=False: _Fake(0.5)
    monkeypatch.setitem(sys.modules, module.__name__, module)
    monkeypatch.setitem(claims.CLAIMS, "fake", ("fake", "a claim for the test"))


def test_every_registered_claim_has_a_module_with_reproduce():
    for key, (module, summary) in claims.CLAIMS.items():
        m = importlib.import_module(f"sensorimotor.experiments.claims.{module}")
        assert callable(m.reproduce), key
        assert summary


def test_run_claims_gathers_results_and_refuses_unknown_keys(fake):
    result = run_claims(["fake"])
    assert isinstance(result, ClaimsResult) and result["fake"].ratio == 0.5
    entry = result.to_dict()["fake"]
    assert entry["verdict"] == "reproduced" and entry["measured"] == {"ratio": 0.5}
    assert entry["source"] == "000 §0" and "0.50" in entry["outcome"]
    assert "measured" not in result.summary()["fake"]
    assert "[fake] 000 §0" in result.table() and "ratio 0.500" in result.table()
    with pytest.raises(KeyError, match="no claim 'other'"):
        result["other"]
    with pytest.raises(ValueError, match="unknown claim 'nope'"):
        run_claims(["nope"])


def test_numbers_not_measured_are_written_as_null(fake):
    result = ClaimsResult([_Fake(float("nan"))])
    assert result.to_dict()["fake"]["measured"] == {"ratio": None}
    assert claims.finite({"a": [1.0, float("inf"), (2, float("-inf"))], "b": "x"}) == {
        "a": [1.0, None, [2, None]],
        "b": "x",
    }


def test_the_verdict_follows_the_measured_number():
    assert _Fake(0.5).verdict is Verdict.REPRODUCED and _Fake(0.9).verdict is Verdict.NOT


def test_pda_reproduce_claims_writes_the_json_and_pictures(fake, tmp_path, capsys):
    assert main(["reproduce", "claims", "fake", "--out", str(tmp_path), "--no-progress"]) == 0
    assert "reproduced: the error fell by 0.50" in capsys.readouterr().out
    written = json.loads((tmp_path / "claims.json").read_text())
    assert written["fake"]["measured"]["ratio"] == 0.5
    assert (tmp_path / "fake_ratio.png").read_bytes()[:4] == b"\x89PNG"


def test_pda_reproduce_claims_refuses_an_unknown_claim(tmp_path, capsys):
    assert main(["reproduce", "claims", "bogus", "--out", str(tmp_path)]) == 2
    assert "unknown claim 'bogus'; choose from changing" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
