"""The envs' examples run: the ARS trainer (2 iterations, a smoke run) and the baselines."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium", reason="the gym extra is not installed")

EXAMPLES = Path(__file__).parents[2] / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_ars_smoke_run_and_figure(tmp_path):
    ars = _load("gym_ars")
    lines = []
    w, history = ars.train(iterations=2, directions=2, top=1, log=lines.append)
    assert len(history) == 2 == len(lines) and w.shape == (6,)
    assert np.any(w != 0.0) and all(np.isfinite(h["mean_return"]) for h in history)
    summary = ars.compare_with_lqr(w, episodes=2)
    assert summary["lqr"]["fell_percent"] == 0.0
    ars.plot(history, summary, tmp_path / "curve.png")
    assert (tmp_path / "curve.png").stat().st_size > 1000


def test_baselines_lqr_holds_the_pneumatic_rig():
    result = _load("gym_baselines").run("pneumatic", "stabilise", "lqr", episodes=2, seed=0)
    assert result["ended_early"] == 0.0 and result["mean_return"] < 0.0
