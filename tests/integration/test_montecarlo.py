"""Monte-Carlo and sweeps as users meet them: the CLI, run folders, resume, retry, Dask."""

import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cartseesaw.cli import main
from cartseesaw.sweep.executor import open_pool, run_chunks
from tests.tolerances import FAST_KERNEL_ATOL, FAST_KERNEL_RTOL, STREAMING_METRICS_RTOL

MC = ["montecarlo", "--controller", "state-feedback", "--x0", "0.08,0,0,0", "--duration", "1",
      "--n", "12", "--vary", "cart_mass=10%", "--vary", "spring_stiffness=normal:5%",
      "--workers", "2"]  # fmt: skip


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def read_rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow
def test_montecarlo_writes_folder_and_rerun_reproduces_a_row(tmp_path, capsys):
    out = tmp_path / "mc"
    code, text, err = run_cli(capsys, *MC, "--out", str(out), "--chunk-size", "5", "--json")
    assert code == 0, err
    assert err == ""  # quiet when not on a terminal
    summary = json.loads(text)
    assert summary["n"] == 12 and summary["chunks"] == 3
    assert set(summary["metrics"]) >= {"iae_r", "settling_time_r", "peak_force"}
    rows = read_rows(out / "samples.csv")
    assert len(rows) == 12
    # The summary's fractions are those of the rows written: every run completes inside the
    # stroke, and none is 'settled' yet, as 1 s is too short for the paper gains' ζ = 0.003
    # seesaw mode to stop moving the cart by more than a tenth of its 80 mm step.
    column = {k: [float(r[k]) for r in rows] for k in ("status", "within_stroke", "settled")}
    assert column["status"] == [0.0] * 12 and summary["fraction_completed"] == 1.0
    assert column["within_stroke"] == [1.0] * 12 and summary["fraction_within_stroke"] == 1.0
    assert summary["fraction_settled"] == sum(column["settled"]) / 12 == 0.0
    assert summary["fraction_ok"] == 0.0  # ok needs settled
    assert (out / "report.html").read_text().count("data:image/png;base64") == 1
    worst = summary["worst"][0]
    assert worst["rerun"].endswith(f"--rerun {worst['index']}")
    code, text, _ = run_cli(capsys, *MC, "--rerun", str(worst["index"]), "--json")
    assert code == 0
    again = json.loads(text)
    row = rows[worst["index"]]
    assert again["params"]["cart_mass"] == pytest.approx(float(row["cart_mass"]), rel=1e-15)
    assert again["metrics"]["iae_r"] == pytest.approx(
        float(row["iae_r"]), rel=STREAMING_METRICS_RTOL
    )


@pytest.mark.slow
def test_resume_reruns_only_missing_chunks(tmp_path, capsys):
    out = tmp_path / "mc"
    args = [*MC, "--out", str(out), "--chunk-size", "4", "--json"]
    assert run_cli(capsys, *args)[0] == 0
    chunks = sorted((out / "chunks").iterdir())
    before = {p.name: p.stat().st_mtime_ns for p in chunks}
    full = read_rows(out / "samples.csv")
    chunks[1].unlink()
    (out / "samples.csv").unlink()
    code, _, err = run_cli(capsys, *args)
    assert code == 2 and "--resume" in err
    time.sleep(0.01)
    assert run_cli(capsys, *args, "--resume")[0] == 0
    after = {p.name: p.stat().st_mtime_ns for p in (out / "chunks").iterdir()}
    assert after[chunks[0].name] == before[chunks[0].name]
    assert after[chunks[1].name] != before[chunks[1].name]
    assert read_rows(out / "samples.csv") == full
    code, _, err = run_cli(capsys, *[a if a != "12" else "13" for a in args], "--resume")
    assert code == 2 and "same command" in err


def test_default_runs_in_process_on_the_fast_kernel_within_round_off_of_exact(tmp_path, capsys):
    base = [a for a in MC if a not in ("--workers", "2")]
    rows = {}
    for kernel in ("fast", "exact"):
        out = tmp_path / kernel
        code, text, err = run_cli(capsys, *base, "--kernel", kernel, "--out", str(out), "--json")
        assert code == 0, err
        assert err == ""
        summary = json.loads(text)
        assert summary["executor"].startswith("in process") and summary["kernel"] == kernel
        assert "kernel_note" not in summary
        rows[kernel] = read_rows(out / "samples.csv")
    assert len(rows["fast"]) == 12
    for fast, exact in zip(rows["fast"], rows["exact"], strict=True):
        for name in ("iae_r", "ise_theta", "peak_force", "max_abs_r", "settling_time_r"):
            assert float(fast[name]) == pytest.approx(
                float(exact[name]), rel=FAST_KERNEL_RTOL, abs=FAST_KERNEL_ATOL
            ), name


def test_pneumatic_rig_runs_the_fast_kernel_and_the_exact_one_on_request(tmp_path, capsys):
    base = ["montecarlo", "--rig", "pneumatic", "--controller", "paper-lqr", "--duration",
            "0.05", "--n", "3", "--vary", "cart_mass=10%", "--json"]  # fmt: skip
    rows = {}
    for kernel in ("fast", "exact"):
        out = tmp_path / kernel
        code, text, err = run_cli(capsys, *base, "--kernel", kernel, "--out", str(out))
        assert code == 0, err
        summary = json.loads(text)
        assert summary["kernel"] == kernel and "kernel_note" not in summary and err == ""
        rows[kernel] = read_rows(out / "samples.csv")
    assert rows["fast"] == rows["exact"]  # the pneumatic lane kernel is exact bit for bit


def test_a_batch_the_fast_kernel_does_not_cover_says_so_in_one_line(capsys):
    code, text, err = run_cli(capsys, "montecarlo", "--rig", "pneumatic", "--plant", "linear",
                              "--controller", "paper-lqr", "--duration", "0.05", "--n", "2",
                              "--json")  # fmt: skip
    assert code == 0, err
    summary = json.loads(text)
    assert summary["kernel"] == "exact"
    assert err.count("\n") == 1 and "fast kernel does not cover" in err
    assert summary["kernel_note"] in err


def test_varying_an_actuator_parameter_of_the_pneumatic_rig_is_said_to_run_exact(capsys):
    # The pneumatic lane kernel's blocks share one actuator vector: three supply pressures in
    # three rollouts of a chunk leave them mostly empty, so the chunk runs exact, and the summary
    # says so (one rollout per chunk, the default at n = 3, would run fast)
    code, text, err = run_cli(capsys, "montecarlo", "--rig", "pneumatic", "--controller",
                              "paper-lqr", "--duration", "0.05", "--n", "3", "--vary",
                              "supply_pressure_abs=5%", "--chunk-size", "3", "--json")  # fmt: skip
    assert code == 0, err
    summary = json.loads(text)
    assert summary["kernel"] == "exact"
    assert err.count("\n") == 1 and "3 different actuator parameter sets" in err


def test_sweep_runs_in_process_on_both_kernels_alike(tmp_path, capsys):
    rows = {}
    for kernel in ("fast", "exact"):
        out = tmp_path / kernel
        code, text, err = run_cli(capsys, "sweep", "--controller", "lqr", "--x0", "0.05,0,0,0",
                                  "--duration", "1", "--grid", "q_r=1,100", "--kernel", kernel,
                                  "--out", str(out), "--json")  # fmt: skip
        assert code == 0, err
        summary = json.loads(text)
        assert summary["executor"].startswith("in process") and summary["kernel"] == kernel
        rows[kernel] = read_rows(out / "points.csv")
    assert len(rows["fast"]) == 2
    for fast, exact in zip(rows["fast"], rows["exact"], strict=True):
        assert float(fast["iae_r"]) == pytest.approx(
            float(exact["iae_r"]), rel=FAST_KERNEL_RTOL, abs=FAST_KERNEL_ATOL
        )
    assert rows["fast"][0]["iae_r"] != rows["fast"][1]["iae_r"]  # the designs differ


def die_once(task):
    """Kill the worker process the first time a chunk runs (a marker file remembers)."""
    marker, value = task
    if value == 1 and not os.path.exists(marker):
        Path(marker).write_text("died")
        os._exit(1)
    return {"value": np.array([value * 10])}


def test_chunk_whose_worker_died_is_retried(tmp_path):
    marker = str(tmp_path / "marker")
    tasks = [(marker, v) for v in range(4)]
    with open_pool(workers=2) as pool:
        results = run_chunks(die_once, tasks, tmp_path / "chunks", pool)
    assert [int(r["value"][0]) for r in results] == [0, 10, 20, 30]
    assert Path(marker).exists()
    assert len(list((tmp_path / "chunks").glob("chunk_*.npz"))) == 4


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_numbers(tmp_path, capsys):
    code, text, err = run_cli(capsys, *MC, "--json")
    assert code == 0, err
    local = json.loads(text)
    code, text, err = run_cli(capsys, *MC, "--dask-local", "2", "--out", str(tmp_path / "d"),
                              "--json")  # fmt: skip
    assert code == 0, err
    dask = json.loads(text)
    assert "LocalCluster" in dask["executor"]
    assert dask["metrics"] == local["metrics"]
    assert dask["worst"] == local["worst"]
    assert not any(p.name.startswith("cartseesaw-dask-") for p in (tmp_path / "d").iterdir())


@pytest.mark.slow
def test_dask_worker_death_is_survived(tmp_path):
    marker = str(tmp_path / "marker")
    with open_pool(dask_local=2, scratch_dir=tmp_path) as pool:
        results = run_chunks(die_once, [(marker, v) for v in range(4)], tmp_path / "c", pool)
    assert [int(r["value"][0]) for r in results] == [0, 10, 20, 30]


def test_unreachable_scheduler_is_a_quick_clear_error(capsys):
    start = time.perf_counter()
    code, _, err = run_cli(capsys, *MC, "--scheduler", "tcp://127.0.0.1:9")
    assert time.perf_counter() - start < 10
    assert code == 2
    assert err.count("\n") == 1 and "reachable Dask scheduler" in err


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["montecarlo", "--n", "0"], "--n: got 0"),
        (["montecarlo", "--n", "5", "--vary", "mass=10%"], "valid names: cart_mass"),
        (["montecarlo", "--n", "5", "--vary", "cart_mass=200%"], "non-physical"),
        (["montecarlo", "--n", "5", "--scheduler", "localhost"], "tcp://HOST:PORT"),
        (["montecarlo", "--n", "5", "--resume"], "--resume"),
        (["montecarlo", "--n", "5", "--estimator", "kalman"], "ideal estimator"),
        (["sweep", "--grid", "cart_mass=1:2:lin:0"], "at least one point"),
        (["sweep"], "at least one grid axis"),
        (["sweep", "--grid", "cart_mass=-1,0.3"], "cart_mass: got -1.0"),
    ],
)
def test_bad_input_is_one_line_exit_2(capsys, args, match):
    code, _, err = run_cli(capsys, *args)
    assert code == 2
    assert err.count("\n") == 1 and match in err


@pytest.mark.slow
def test_sweep_best_design_command_reproduces_it(tmp_path, capsys):
    args = ["sweep", "--controller", "state-feedback", "--x0", "0.08,0,0,0", "--duration", "6",
            "--grid", "cart_mass=0.3:0.45:lin:3", "--grid", "spring_stiffness=7,9,11",
            "--workers", "2", "--out", str(tmp_path / "s"), "--json"]  # fmt: skip
    code, text, err = run_cli(capsys, *args)
    assert code == 0, err
    summary = json.loads(text)
    assert summary["n"] == 9 and summary["front"]
    best = summary["best"]
    assert best in summary["front"]
    command = best["command"].split()
    assert command[:2] == ["cartseesaw", "simulate"]
    code, text, _ = run_cli(capsys, *command[1:], "--json")
    assert code == 0
    single = json.loads(text)
    for name in ("settling_time_r", "overshoot_r", "force_effort"):
        assert single[name] == pytest.approx(best[name], rel=STREAMING_METRICS_RTOL)
    assert (tmp_path / "s" / "report.html").exists()
    assert len(read_rows(tmp_path / "s" / "points.csv")) == 9


def test_progress_bar_on_a_terminal_only():
    from io import StringIO

    from cartseesaw.sweep.executor import Progress

    class Tty(StringIO):
        def isatty(self):
            return True

    tty, pipe = Tty(), StringIO()
    for stream in (tty, pipe):
        bar = Progress(4, "mc", stream=stream)
        bar.update(2)
        bar.update(4)
    assert "2/4 chunks" in tty.getvalue() and tty.getvalue().endswith("\n")
    assert pipe.getvalue() == ""


@pytest.mark.slow
def test_cli_subprocess_montecarlo_is_quiet_when_piped(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2] / "src")}
    proc = subprocess.run(
        [sys.executable, "-m", "cartseesaw", *MC[:-2], "--workers", "1"],
        capture_output=True, text=True, env=env, timeout=300, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("Monte-Carlo: controller state-feedback, N = 12, ")
    assert lines[1] == (
        "  ok 0.0 % (completed, settled, off the end stops); settled 0.0 %, within stroke "
        "100.0 %, completed 100.0 %"
    )
    assert "rerun: cartseesaw montecarlo" in proc.stdout
    assert "\r" not in proc.stdout and "chunks" not in proc.stdout  # no progress bar in a pipe


@pytest.mark.slow
def test_sweep_over_lqr_weights_by_entry(capsys):
    args = ["sweep", "--controller", "lqr-ff", "--x0", "0.08,0,0,0", "--duration", "4",
            "--grid", "q_r=1:1000:log:3", "--grid", "q_theta_dot=10,100", "--workers", "2",
            "--json"]  # fmt: skip
    code, text, err = run_cli(capsys, *args)
    assert code == 0, err
    summary = json.loads(text)
    assert summary["n"] == 6 and summary["best"]
    q_r = summary["best"]["values"]["q_r"]
    assert f"--set q=[{q_r!r}," in summary["best"]["command"]
    code, _, err = run_cli(capsys, "sweep", "--controller", "lqr", "--grid", "q_x=1,2")
    assert code == 2 and "q_theta_dot" in err


@pytest.mark.slow
def test_rerun_command_keeps_lqr_weights(capsys):
    args = ["montecarlo", "--controller", "lqr", "--q", "50,1,10,100", "--x0", "0.05,0,0,0",
            "--duration", "0.5", "--n", "3", "--vary", "cart_mass=5%", "--workers", "1",
            "--json"]  # fmt: skip
    code, text, err = run_cli(capsys, *args)
    assert code == 0, err
    rerun = json.loads(text)["worst"][0]["rerun"]
    assert "--q 50,1,10,100" in rerun
    code, text, _ = run_cli(capsys, *rerun.split()[1:], "--json")
    assert code == 0
    assert json.loads(text)["metrics"]["status"] == "ok"


@pytest.mark.slow
def test_sweep_without_a_step_says_so_and_lists_each_front_point_once(capsys):
    args = ["sweep", "--controller", "lqr", "--duration", "1", "--grid", "q_r=1,10,100",
            "--workers", "1"]  # fmt: skip
    code, text, err = run_cli(capsys, *args, "--json")
    assert code == 0, err
    summary = json.loads(text)
    assert summary["step_r"] is False and "no step in r" in summary["note"]
    objectives = [tuple(p[o] for o in summary["objectives"]) for p in summary["front"]]
    assert len(objectives) == len(set(objectives)) == 1
    code, text, err = run_cli(capsys, *args)
    assert code == 0 and "note: no step in r" in text and "nan %" not in text


@pytest.mark.slow
def test_resume_recomputes_a_chunk_copied_over_another(tmp_path, capsys):
    import shutil

    out = tmp_path / "mc"
    args = [*MC, "--out", str(out), "--chunk-size", "4", "--json"]
    assert run_cli(capsys, *args)[0] == 0
    full = read_rows(out / "samples.csv")
    chunks = sorted((out / "chunks").glob("chunk_*.npz"))
    shutil.copyfile(chunks[0], chunks[1])  # a valid chunk, in the wrong place
    code, _, err = run_cli(capsys, *args, "--resume")
    assert code == 0, err
    assert "chunk 1 (chunk_00001.npz) is bad: it holds chunk 0" in err
    assert "resume: reused 2 of 3 chunks, computing 1" in err
    assert read_rows(out / "samples.csv") == full


@pytest.mark.parametrize("rig", ["paper", "pneumatic"])
def test_cold_numba_cache_is_detected(tmp_path, rig):
    # The kernel checked is the one the task's rig runs (the pneumatic rig's lane kernel there).
    code = (
        "from cartseesaw.scenario import scenario_from_dict; import numpy as np;"
        "from cartseesaw.sweep.tasks import ChunkTask, kernels_cached;"
        f"d = scenario_from_dict({{'preset': '{rig}'}}).to_dict();"
        "print(kernels_cached(ChunkTask(scenario=d, start=0, seeds=np.array([1]))))"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty-cache")}
    env["PYTHONPATH"] = str(Path(__file__).parents[2] / "src")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=120, check=True)  # fmt: skip
    assert proc.stdout.strip() == "False"


def test_compiling_message_only_on_a_cold_cache(monkeypatch):
    import concurrent.futures as cf

    from cartseesaw.scenario import scenario_from_dict
    from cartseesaw.sweep import tasks as tasks_mod
    from cartseesaw.sweep.executor import Pool

    data = scenario_from_dict({"controller": {"name": "lqr"}, "sim": {"duration": 0.01}}).to_dict()
    task = tasks_mod.ChunkTask(scenario=data, start=0, seeds=np.array([1]))
    pool = Pool(lambda: cf.ThreadPoolExecutor(1), lambda: None, "threads")
    try:
        for cached, expected in ((False, 1), (True, 0)):
            monkeypatch.setattr(tasks_mod, "kernels_cached", lambda task=None, c=cached: c)
            notes = []
            tasks_mod.run_plan([task], {"k": 1}, pool, label="t", progress=True,
                               notify=notes.append)  # fmt: skip
            assert sum("compiling kernels (first run only" in n for n in notes) == expected
    finally:
        pool.close()
