"""The Python examples of the README and the documentation run as written."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCKS = [
    pytest.param(code, id=f"{page.name}-{i}")
    for page in PAGES
    for i, code in enumerate(re.findall(r"^```python\n(.*?)^```$", page.read_text(), re.S | re.M))
]


def test_the_readme_has_an_example():
    assert any(param.id.startswith("README.md") for param in BLOCKS)


@pytest.mark.parametrize("code", BLOCKS)
def test_an_example_runs_as_written(code, monkeypatch):
    monkeypatch.chdir(ROOT)  # the examples name files of the repository (tests/data/…) and write nothing
    namespace: dict = {}
    exec(compile(code, "<example>", "exec"), namespace)
    assert {k for k in namespace if not k.startswith("__")}, "the example defines nothing"
