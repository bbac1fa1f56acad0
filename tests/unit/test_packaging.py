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


def test_what_reproduce_runs_needs_only_the_base_install():
    """The README's first command installs no extra: every controller of the experiments that
    `reproduce` runs (both rigs) must build from the base dependencies. mpc's default QP solver
    is the one that has to be there (a fresh install once failed on it)."""
    from cartseesaw.controllers.mpc_qp import SOLVERS
    from cartseesaw.experiments.pneumatic import PNEUMATIC_ADDED

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    base = {
        re.split(r"[<>=\[ ;]", d, maxsplit=1)[0].lower() for d in project["project"]["dependencies"]
    }
    used = {entry.name for entry in PNEUMATIC_ADDED}
    for path in (ROOT / "src" / "cartseesaw" / "experiments").glob("*.toml"):
        for c in tomllib.loads(path.read_text()).get("controllers", []):
            used.add(c if isinstance(c, str) else c["name"])
    assert "mpc" in used
    assert SOLVERS[0] in base
