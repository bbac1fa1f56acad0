"""The version is written once, and the changelog describes it."""

import re
import tomllib
from pathlib import Path

import cartseesaw

ROOT = Path(__file__).parents[2]


def test_version_lives_in_one_place():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"]
    assert "version" in project["project"]["dynamic"]
    dynamic = project["tool"]["setuptools"]["dynamic"]["version"]
    assert dynamic == {"attr": "cartseesaw.__version__"}
    assert re.fullmatch(r"\d+\.\d+\.\d+", cartseesaw.__version__)
    assert "build>=1.0" in project["project"]["optional-dependencies"]["test"]


def test_changelog_covers_the_current_version():
    text = (ROOT / "CHANGELOG.md").read_text()
    headings = re.findall(r"^## (.+)$", text, flags=re.M)
    assert headings[0] == "Unreleased"
    assert cartseesaw.__version__ in headings[1:]


def test_ci_runs_the_wheel_smoke_test():
    ci = (ROOT / ".ci" / "run").read_text()
    assert "bash .ci/wheel_smoke.sh" in ci
    smoke = (ROOT / ".ci" / "wheel_smoke.sh").read_text()
    for step in ("python3 -m build", "venv", 'cartseesaw" reproduce', "lab --port"):
        assert step in smoke
