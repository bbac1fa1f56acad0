"""The real-time runner against the virtual rig, in process and in its own process."""

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cartseesaw.cli import main
from cartseesaw.controllers.base import AbstractController
from cartseesaw.controllers.registry import make_controller
from cartseesaw.errors import ParameterError
from cartseesaw.io.recorder import LiveRecorder, verify_recording
from cartseesaw.io.runfolder import read_trace, trace_table
from cartseesaw.rig import Limits, Runner, RunnerSettings, TelemetryQueue, VirtualRig
from cartseesaw.rig.process import ProcessRig
from cartseesaw.scenario import run_scenario, scenario_from_dict
from tests.tolerances import KILL_LOSS_S, SAFE_STATE_PERIODS, TEST_MAX_LATENESS_S

SRC = str(Path(__file__).resolve().parents[2] / "src")
NOISE = ["--param", "position_noise_std=2e-5", "--param", "angle_noise_std=2e-5"]
SCENARIO = {
    "initial": {"r_mm": 40.0},
    "controller": {"name": "state-feedback", "feedforward": True},
    "reference": {"setpoint_mm": 20.0},
    "params": {"position_noise_std": 2e-5, "angle_noise_std": 2e-5},
    "disturbance": [{"channel": "load_torque", "start": 0.3, "value": 0.02}],
    "sim": {"duration": 0.8, "seed": 11},
}
WALL_CLOCK_ATTEMPTS = 3
REALTIME_PRIORITY = 10
MIN_KEPT_ROWS = 20
RIG_TOML = f"""
[runner]
max_lateness_ms = {TEST_MAX_LATENESS_S * 1e3:g}
max_late_periods = 100000
realtime_priority = {REALTIME_PRIORITY}  # where permitted: a busy shared machine is slow to wake
"""


def settings(dt=1e-3):
    return RunnerSettings(dt=dt, max_lateness=TEST_MAX_LATENESS_S, max_late_periods=10**6)


def make_runner(rig, sc, **kw):
    rig_params = sc.rig()
    return Runner(
        rig,
        make_controller(sc.controller, rig_params, sc.controller_settings),
        rig_params=rig_params,
        controller_name=sc.controller,
        controller_settings=sc.controller_settings,
        reference=sc.reference,
        duration=sc.duration,
        settings=kw.pop("settings", settings(sc.timing.dt)),
        delay_steps=sc.timing.delay_steps,
        **kw,
    )


@pytest.fixture
def children_before():
    """The child processes alive when the test starts (other tests may leave helpers running)."""
    return set(child_processes())


def new_children(before):
    return [pid for pid in child_processes() if pid not in before]


def child_processes():
    me = str(os.getpid())
    out = []
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[1] == me and fields[0] != "Z":
                out.append(int(pid))
    return out


# -- a virtual-rig run equals the offline simulation --------------------------------------------


@pytest.mark.parametrize("kind", ["virtual", "virtual-process"])
@pytest.mark.parametrize("delay", [0, 1])
def test_lockstep_run_equals_the_offline_simulation_bit_for_bit(kind, delay):
    sc = scenario_from_dict({**SCENARIO, "sim": {**SCENARIO["sim"], "delay_steps": delay}})
    offline = run_scenario(sc)
    rig = (
        VirtualRig.from_scenario(sc, lockstep=True)
        if kind == "virtual"
        else ProcessRig(sc, lockstep=True)
    )
    with rig:
        outcome = make_runner(rig, sc).run()
    assert outcome.ok, outcome.status
    names, expected = trace_table(offline)
    live_names, live = trace_table(outcome.result)
    assert live_names == names
    np.testing.assert_array_equal(live, expected)


def test_a_pneumatic_lockstep_run_equals_the_offline_simulation_bit_for_bit():
    # The virtual pneumatic rig turns the runner's force into valve and transducer voltages
    # through the same force adapter and tube delay line as simulate (it once wrote the force
    # as valve A's voltage and left the regulator at 0 V: the pressures fell to atmosphere).
    sc = scenario_from_dict(
        {
            "preset": "pneumatic",
            "controller": {"name": "supervisory-smooth"},
            "reference": {"setpoint_mm": 30.0},
            "sim": {"duration": 0.6, "seed": 3},
        }
    )
    offline = run_scenario(sc)
    with VirtualRig.from_scenario(sc, lockstep=True) as rig:
        outcome = make_runner(rig, sc).run()
    assert outcome.ok, outcome.status
    names, expected = trace_table(offline)
    live_names, live = trace_table(outcome.result)
    # the live trace records the rig's readings, not the offline trace's valve-voltage columns;
    # its "force" is the force written to the rig, offline's the cylinder's A·(p_a - p_b)
    shared = [n for n in live_names if n in names and n != "force"]
    assert {"r", "theta", "p_a", "p_b", "p_reg", "z_seal", "r_meas", "mode"} <= set(shared)
    live_cols = [live_names.index(n) for n in shared]
    offline_cols = [names.index(n) for n in shared]
    np.testing.assert_array_equal(live[:, live_cols], expected[:, offline_cols])
    p_reg = live[:, live_names.index("p_reg")]
    assert p_reg.min() > 0.99 * p_reg[0] > 5e5  # the regulator holds its ~5.5 bar abs
    assert live[-1, live_names.index("r")] > 1e-3  # the cart moved toward the set point


@pytest.mark.slow
@pytest.mark.parametrize(
    "controller", ["paper-lqr", "lqr-ff", "paper-supervisory", "supervisory-smooth", "pid", "place"]
)
def test_every_registered_controller_family_runs_live_as_offline(controller):
    sc = scenario_from_dict({**SCENARIO, "controller": {"name": controller}})
    offline = run_scenario(sc)
    with VirtualRig.from_scenario(sc, lockstep=True) as rig:
        outcome = make_runner(rig, sc).run()
    assert offline.ok, offline.status
    assert outcome.ok, outcome.status  # every family completes this scenario, live as offline
    names, expected = trace_table(offline)
    live_names, live = trace_table(outcome.result)
    assert live_names == names
    np.testing.assert_array_equal(live, expected)  # every row, every column


@pytest.mark.slow
def test_wall_clock_run_equals_the_offline_simulation_while_deadlines_are_kept():
    sc = scenario_from_dict(SCENARIO)
    offline = run_scenario(sc)
    _, expected = trace_table(offline)
    prefixes = []
    for _attempt in range(WALL_CLOCK_ATTEMPTS):  # a busy machine may make the first sample late
        # SCHED_FIFO where permitted (ignored elsewhere): a shared CI machine keeps few deadlines.
        with ProcessRig(sc, realtime_priority=REALTIME_PRIORITY) as rig:
            fifo = dataclasses.replace(settings(), realtime_priority=REALTIME_PRIORITY)
            outcome = make_runner(rig, sc, settings=fifo).run()
        assert outcome.ok, outcome.status
        steps = outcome.result.info["rig_step"]
        row_k = np.round(outcome.result.time / sc.timing.dt)
        index = np.arange(steps.size)
        kept = np.flatnonzero((steps != index) | (row_k != index))
        prefix = int(kept[0]) if kept.size else steps.size
        _, live = trace_table(outcome.result)
        # Every row up to the first missed deadline is the offline row, bit for bit.
        np.testing.assert_array_equal(live[:prefix], expected[:prefix])
        # Past it the plant moved on with the input held; it is never behind the loop.
        assert np.all(steps >= row_k)
        prefixes.append(prefix)
        if prefix >= MIN_KEPT_ROWS:
            break
    assert max(prefixes) >= MIN_KEPT_ROWS, prefixes


# -- faults end in the safe state within two periods ----------------------------------------------

FAULTS = [
    ("sensor_nan@0.3:theta", "limit", "non-finite"),
    ("sensor_stuck@0.3:r", "sensor", "frozen"),
    ("valve_stuck@0.3=1.0", "limit", "beyond"),
    ("supply_lost@0.3", "limit", "supply pressure"),
    (f"latency@0.3={TEST_MAX_LATENESS_S + 0.2:g}", "watchdog", "overran"),
    ("rig_died@0.3", "rig lost", "closed the connection"),
]


@pytest.mark.parametrize(("fault", "kind", "words"), FAULTS, ids=[f[0] for f in FAULTS])
def test_each_fault_ends_in_the_safe_state_and_the_recording_is_intact(
    tmp_path, capsys, fault, kind, words, children_before
):
    (tmp_path / "rig.toml").write_text(RIG_TOML)
    out = tmp_path / "run"
    code = main(
        [
            "run",
            "--backend",
            "virtual-process",
            "--rig-config",
            str(tmp_path / "rig.toml"),
            "--controller",
            "state-feedback",
            "--set",
            "feedforward=true",
            *NOISE,
            "--duration",
            "3",
            "--fault",
            fault,
            "--out",
            str(out),
            "--json",
        ]
    )
    printed = json.loads(capsys.readouterr().out)
    assert code == 3, printed
    meta = json.loads((out / "meta.json").read_text())
    assert meta["status"].startswith(f"safe state: {kind}:"), meta["status"]
    assert words in meta["status"]
    f = meta["fault"]
    assert f["safe_step"] - f["detected_step"] <= SAFE_STATE_PERIODS
    if kind != "rig lost":  # the rig itself says when it went safe
        assert meta["rig_status"]["safe"]
        assert meta["rig_status"]["safe_at_step"] - f["detected_step"] <= SAFE_STATE_PERIODS
    else:
        assert meta["rig_status"]["exit_code"] == 3
    report = verify_recording(out)
    assert report.intact and report.closed, report.problems
    assert report.t_end == pytest.approx(f["t"])
    trace = read_trace(out / "trace.csv")
    before = trace["t"] < 0.3
    assert np.all(np.isfinite(trace["r_meas"][before])) and np.all(np.isfinite(trace["r"][:-1]))
    assert (out / "metrics.json").is_file() and (out / "timing.json").is_file()
    assert not new_children(children_before)


class FailingController(AbstractController):
    name = "failing"

    def initial_state(self):
        return 0

    def step(self, state, measurement, reference, t):
        if t >= 0.2:
            raise RuntimeError("gain table corrupted")
        return 0.0, state + 1


def test_a_controller_that_raises_ends_in_the_safe_state(tmp_path):
    sc = scenario_from_dict(SCENARIO)
    rig = VirtualRig.from_scenario(sc)
    with rig:
        runner = make_runner(rig, sc)
        runner.controller = FailingController()
        runner.log_names = ()
        rec = LiveRecorder(tmp_path / "run", runner.columns, runner.dt, "", {})
        runner.recorder = rec
        outcome = runner.run()
        rec.close({"status": outcome.status, "fault": outcome.fault}, {})
    assert outcome.status.startswith("safe state: controller: RuntimeError: gain table")
    f = outcome.fault
    assert f["t"] == pytest.approx(0.2)
    assert f["safe_step"] - f["detected_step"] <= SAFE_STATE_PERIODS
    assert rig.status()["safe_at_step"] - f["detected_step"] <= SAFE_STATE_PERIODS
    report = verify_recording(tmp_path / "run")
    assert report.intact and report.closed and report.t_end == pytest.approx(0.2)


def test_non_finite_measurement_and_soft_limits_trip_in_process():
    sc = scenario_from_dict(SCENARIO)
    with VirtualRig.from_scenario(sc, lockstep=True) as rig:
        outcome = make_runner(rig, sc, limits=Limits(angle=math.radians(0.2))).run()
    assert "limit: theta = " in outcome.status and outcome.fault["k"] > 0
    assert abs(outcome.result.measurements[-1, 1]) > math.radians(0.2)
    assert np.all(np.abs(outcome.result.measurements[:-1, 1]) <= math.radians(0.2))
    with VirtualRig.from_scenario(sc, lockstep=True) as rig:
        outcome = make_runner(rig, sc, limits=Limits(stroke=0.035)).run()
    assert "limit: r = 40.00 mm beyond ±35 mm" in outcome.status and outcome.fault["k"] == 0


# -- operators and observers ----------------------------------------------------------------------


def test_commands_apply_at_sample_boundaries_and_are_recorded(tmp_path):
    sc = scenario_from_dict({**SCENARIO, "sim": {**SCENARIO["sim"], "duration": 0.6}})
    with VirtualRig.from_scenario(sc) as rig:
        runner = make_runner(rig, sc)
        batches = []
        posted = []

        def observer(batch):
            batches.append(batch)
            if batch.rows.size and batch.status["t"] > 0.1 and not posted:
                posted.append(runner.post_command({"type": "setpoint", "r": 0.03}))
                runner.post_command({"type": "gains", "settings": {"gains": [8, 3, -0.4, -0.2]}})
                runner.post_command({"type": "disturbance", "channel": "cart_force", "value": 0.01})

        runner.subscribe(observer)
        with pytest.raises(ParameterError, match="command.r"):
            runner.post_command({"type": "setpoint", "r": 0.5})
        with pytest.raises(ParameterError, match="command.type"):
            runner.post_command({"type": "warp"})
        outcome = runner.run()
    assert outcome.ok, outcome.status
    kinds = [c["type"] for c in outcome.commands]
    assert kinds == ["setpoint", "gains", "disturbance"]
    k = outcome.commands[0]["applied_k"]
    t = outcome.result.time
    row = int(np.flatnonzero(np.round(t / sc.timing.dt) == k)[0])
    r_ref = outcome.result.reference[:, 0]
    assert r_ref[row - 1] == pytest.approx(0.02) and r_ref[row] == pytest.approx(0.03)
    for c in outcome.commands:
        assert c["applied_t"] == pytest.approx(c["applied_k"] * sc.timing.dt)
    assert outcome.commands[1]["settings"]["gains"] == [8, 3, -0.4, -0.2]
    cart_push = outcome.result.disturbance[:, 1]
    assert cart_push[-1] == 0.01 and cart_push[0] == 0.0
    rows = np.vstack([b.rows for b in batches if b.rows.size])
    names = batches[0].names
    times = rows[:, names.index("t")]
    assert np.all(np.diff(times) > 0)
    assert np.allclose(np.round(times / 0.005) * 0.005, times)  # every 5th sample
    assert batches[-1].status["state"] in ("done", "safe")


def test_estop_command_ends_in_the_safe_state():
    sc = scenario_from_dict(SCENARIO)
    with VirtualRig.from_scenario(sc) as rig:
        runner = make_runner(rig, sc)
        runner.post_command({"type": "estop", "reason": "operator pressed it"})
        outcome = runner.run()
    assert outcome.status == "safe state: e-stop: command: operator pressed it"
    assert rig.status()["safe"]


# -- signals, kill -9 ---------------------------------------------------------------------------


def start_cli(tmp_path, *extra):
    env = {**os.environ, "PYTHONPATH": SRC}
    out = tmp_path / "run"
    (tmp_path / "rig.toml").write_text(RIG_TOML)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cartseesaw",
            "run",
            "--backend",
            "virtual-process",
            "--controller",
            "state-feedback",
            "--set",
            "feedforward=true",
            "--duration",
            "60",
            "--out",
            str(out),
            "--rig-config",
            str(tmp_path / "rig.toml"),
            *extra,
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    return proc, out


def wait_for_rows(out, seconds, proc, timeout=60.0):
    limit = time.monotonic() + timeout
    trace = out / "trace.csv"
    while time.monotonic() < limit:
        if proc.poll() is not None:
            raise AssertionError(proc.communicate())
        if trace.is_file() and trace.stat().st_size > seconds * 1000 * 200:
            return
        time.sleep(0.05)
    raise AssertionError("the run never got going")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_is_an_estop_and_closes_the_run_folder(tmp_path, sig):
    proc, out = start_cli(tmp_path)
    wait_for_rows(out, 0.5, proc)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    meta = json.loads((out / "meta.json").read_text())
    assert meta["status"] == f"safe state: e-stop: {sig.name}"
    f = meta["fault"]
    assert f["safe_step"] - f["detected_step"] <= SAFE_STATE_PERIODS
    assert meta["rig_status"]["safe_at_step"] - f["detected_step"] <= SAFE_STATE_PERIODS
    report = verify_recording(out)
    assert report.intact and report.closed


@pytest.mark.slow
def test_kill_minus_nine_leaves_a_recording_intact_up_to_the_last_second(tmp_path):
    proc, out = start_cli(tmp_path)
    wait_for_rows(out, 2.0, proc)
    time.sleep(0.5)
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    start_wall = next(e for e in events if e["event"] == "start")["wall"]
    rig_pid = json.loads((out / "meta.json").read_text())["rig"]["pid"]
    proc.kill()
    killed_at = time.time()
    proc.communicate(timeout=10)
    code = main(["recordings", "verify", str(out)])
    assert code == 0
    report = verify_recording(out)
    assert report.intact and not report.closed and report.status == "recording"
    assert report.t_end >= killed_at - start_wall - KILL_LOSS_S
    # The rig process saw its peer vanish and left too.
    limit = time.monotonic() + 10
    while time.monotonic() < limit and Path(f"/proc/{rig_pid}").exists():
        stat = Path(f"/proc/{rig_pid}/stat").read_text().rsplit(")", 1)[1].split()
        if stat[0] == "Z":
            break
        time.sleep(0.05)
    else:
        assert not Path(f"/proc/{rig_pid}").exists()
    verify_cli = subprocess.run(
        [sys.executable, "-m", "cartseesaw", "recordings", "verify", str(out / "trace.csv")],
        env={**os.environ, "PYTHONPATH": SRC},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert verify_cli.returncode == 0 and "intact" in verify_cli.stdout


# -- bad input: a clear error, nothing left half-open -------------------------------------------


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--backend", "virtua"],
            "--backend: got 'virtua', expected one of virtual, virtual-process",
        ),
        (["--dt", "0.00005"], "period: got '0.05 ms', expected a period >= 0.1 ms"),
        (["--backend", "nidaq"], "--rig-config"),
        (["--backend", "virtual", "--fault", "rig_died@1"], "--fault"),
        (["--fault", "melted@1"], "fault.kind: got 'melted'"),
    ],
)
def test_bad_run_input_is_one_line_and_opens_nothing(
    tmp_path, capsys, argv, message, children_before
):
    out = tmp_path / "never"
    code = main(["run", *argv, "--duration", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and err.count("\n") == 1, err
    assert not out.exists() and not new_children(children_before)


def test_nidaq_without_the_driver_is_a_clear_error_and_opens_nothing(
    tmp_path, capsys, monkeypatch, children_before
):
    pytest.importorskip("nidaqmx")
    from cartseesaw import estimators
    from tests.unit.rig.test_nidaq import CHANNELS, MeasuredPositions

    monkeypatch.setitem(estimators._ESTIMATORS, "measured-test", lambda m, dt: MeasuredPositions())
    (tmp_path / "sc.toml").write_text('[estimator]\nname = "measured-test"\n')

    lines = ['[nidaq]\ndevice = "Dev1"\n']
    for role, ch in CHANNELS.items():
        lines.append(f"[nidaq.channels.{role}]")
        for key, value in ch.items():
            if isinstance(value, dict):
                value = "{ " + ", ".join(f"{k} = {v}" for k, v in value.items()) + " }"
            elif isinstance(value, str):
                value = f'"{value}"'
            lines.append(f"{key} = {value}")
    (tmp_path / "rig.toml").write_text("\n".join(lines) + "\n")
    out = tmp_path / "never"
    argv = ["run", "--backend", "nidaq", "--rig-config", str(tmp_path / "rig.toml")]
    argv += ["--duration", "1", "--out", str(out)]
    assert main(["run", str(tmp_path / "sc.toml"), *argv[1:]]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cartseesaw: error: NI-DAQmx driver not found") and err.count("\n") == 1
    assert not out.exists() and not new_children(children_before)
    assert main(argv) == 2  # the real rig has no true state: 'ideal' is refused before opening
    assert "estimator: got 'ideal', expected a real estimator" in capsys.readouterr().err
    assert not out.exists()


def test_rig_is_the_preset_in_run_too_and_backend_picks_what_runs_it(tmp_path, capsys):
    assert main(["simulate", "--rig", "paper", "--duration", "0.05"]) == 0
    (tmp_path / "rig.toml").write_text(RIG_TOML)
    code = main(
        [
            "run",
            "--rig",
            "paper",
            "--backend",
            "virtual",
            "--rig-config",
            str(tmp_path / "rig.toml"),
            "--duration",
            "0.05",
            "--no-record",
        ]
    )
    assert code == 0, capsys.readouterr()
    assert "note:" not in capsys.readouterr().err


def test_the_old_run_rig_spelling_still_works_with_one_note(capsys):
    code = main(["run", "--rig", "virtual", "--duration", "0.05", "--no-record", "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert captured.err.strip() == (
        "cartseesaw: note: 'run --rig virtual' is now 'run --backend virtual'; --rig names the "
        "rig preset in every command"
    )
    assert json.loads(captured.out)["status"]


def test_live_session_in_the_background_for_a_server(tmp_path):
    from cartseesaw.rig.config import rig_config_from_dict
    from cartseesaw.rig.session import LiveSession

    sc = scenario_from_dict({**SCENARIO, "sim": {**SCENARIO["sim"], "duration": 30.0}})
    config = rig_config_from_dict(
        {"runner": {"max_lateness": TEST_MAX_LATENESS_S, "max_late_periods": 10**6}}
    )
    session = LiveSession(sc, rig="virtual", config=config, out=tmp_path / "run")
    batches = []
    session.subscribe(batches.append)
    queue = TelemetryQueue(maxsize=3)
    session.subscribe(queue)
    session.post_command({"type": "setpoint", "r": 0.01})  # kept until the run starts
    assert session.status() == {"state": "idle"}
    session.start()
    limit = time.monotonic() + 20
    while session.status()["t"] < 0.2 and time.monotonic() < limit:
        time.sleep(0.01)
    first = queue.get(timeout=5)
    assert first is not None and first.names[0] == "t"
    session.stop("lab closed")
    outcome = session.wait(timeout=20)
    assert queue.dropped > 0  # nobody read it after the first batch: the oldest went
    assert outcome.status == "stopped by the operator: lab closed"
    assert outcome.commands[0]["type"] == "setpoint" and outcome.commands[0]["applied_k"] == 0
    assert batches and verify_recording(tmp_path / "run").closed
    meta = json.loads((tmp_path / "run" / "meta.json").read_text())
    assert [c["type"] for c in meta["commands"]] == ["setpoint", "stop"]
    assert all("applied_wall" in c and "posted_wall" in c for c in meta["commands"])


def test_live_session_validates_before_opening_anything(tmp_path, children_before):
    from cartseesaw.rig.session import LiveSession

    sc = scenario_from_dict(SCENARIO)
    with pytest.raises(ParameterError, match="rig: got 'vr'"):
        LiveSession(sc, rig="vr", out=tmp_path / "x")
    with pytest.raises(ParameterError, match="rig config"):
        LiveSession(sc, rig="nidaq", out=tmp_path / "x")
    assert not (tmp_path / "x").exists() and not new_children(children_before)


def test_mode_switches_the_controller_at_a_sample_boundary():
    sc = scenario_from_dict(SCENARIO)
    with VirtualRig.from_scenario(sc, lockstep=True) as rig:
        runner = make_runner(rig, sc)
        runner.post_command({"type": "mode", "controller": "constant", "settings": {"force": 0.1}})
        outcome = runner.run()
    # A constant push runs the cart into the soft stroke limit: physics, and the limit works.
    assert outcome.status.startswith("safe state: limit: r = ")
    assert outcome.commands[0]["applied_k"] == 0
    assert np.all(outcome.result.force_cmd[:-1] == 0.1)
    assert outcome.result.info["controller"]["name"] == "constant"


def test_the_rig_edge_imports_no_driver_until_the_nidaq_rig_is_opened():
    code = (
        "import sys, cartseesaw.rig, cartseesaw.rig.session, cartseesaw.cli.run, "
        "cartseesaw.rig.nidaq; print('nidaqmx' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": SRC},
    )
    assert out.stdout.strip() == "False"


def test_status_line_prints_the_newest_sample():
    import io

    from cartseesaw.cli.run import StatusLine
    from cartseesaw.rig import TelemetryBatch

    stream = io.StringIO()
    line = StatusLine(stream)
    names = ("t", "r_meas", "theta_meas", "force")
    status = {"state": "running", "duration": 5.0, "late_periods": 2, "max_lateness": 1e-4}
    line(TelemetryBatch(names, np.array([[1.0, 0.01, 0.0, 0.2], [1.005, 0.02, 0.0, 0.1]]), status))
    assert stream.getvalue().startswith("\r  t   1.005/5 s  r +20.00 mm")
    assert "late 2  max 100 us  [running]" in stream.getvalue()


def test_the_rig_config_period_replaces_the_scenario_dt():
    from cartseesaw.rig.config import rig_config_from_dict
    from cartseesaw.rig.session import LiveSession

    sc = scenario_from_dict(SCENARIO)
    config = rig_config_from_dict({"runner": {"period_ms": 2.0}})
    session = LiveSession(sc, rig="virtual", config=config)
    assert session.scenario.timing.dt == pytest.approx(2e-3)
    assert session.settings.dt == pytest.approx(2e-3)
    assert LiveSession(sc, rig="virtual").settings.dt == sc.timing.dt


def test_a_rig_that_went_safe_by_itself_stops_the_run():
    sc = scenario_from_dict(SCENARIO)
    with ProcessRig(sc, lockstep=True, watchdog_timeout=0.05) as rig:
        runner = make_runner(rig, sc)
        original = rig.read
        calls = []

        def slow_read():
            calls.append(1)
            if len(calls) == 10:
                time.sleep(0.3)  # the loop goes quiet: the rig process's own watchdog fires
            return original()

        rig.read = slow_read
        outcome = runner.run()
    assert outcome.status.startswith("safe state: rig: the rig entered its safe state by itself")
    assert outcome.fault["k"] == 9
