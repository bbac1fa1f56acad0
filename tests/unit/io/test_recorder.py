import json

import pytest

from cartseesaw.io.recorder import LiveRecorder, verify_recording

COLUMNS = ("t", "a", "b")


def record(tmp_path, rows=50, close=True):
    out = tmp_path / "run"
    rec = LiveRecorder(out, COLUMNS, 1e-3, "# scenario\n", {"seed": 1})
    for k in range(rows):
        rec.append([k * 1e-3, k * 0.5, -k])
    rec.event({"event": "command", "type": "setpoint", "r": 0.01, "applied_k": 3})
    if close:
        rec.close({"status": "ok"}, {"metrics.json": {"x": 1.0}})
    else:
        rec.abandon()
    return out


def test_closed_recording_verifies_with_checksum(tmp_path):
    out = record(tmp_path)
    report = verify_recording(out)
    assert report.intact and report.closed
    assert report.rows == 50 and report.t_end == pytest.approx(0.049)
    assert report.events == 1 and report.status == "ok"
    meta = json.loads((out / "meta.json").read_text())
    assert meta["recording"]["rows"] == 50 and meta["seed"] == 1
    assert verify_recording(out / "trace.csv").intact


def test_interrupted_recording_with_a_torn_line_is_intact_up_to_its_end(tmp_path):
    out = record(tmp_path, close=False)
    with (out / "trace.csv").open("a") as fh:
        fh.write("0.05,25.0")  # what a kill mid-write leaves
    report = verify_recording(out)
    assert report.intact and not report.closed
    assert report.rows == 50 and report.torn_tail_bytes == len("0.05,25.0")
    assert report.status == "recording"
    assert "torn last line" in report.summary()


@pytest.mark.parametrize(
    ("damage", "problem"),
    [
        (lambda s: s.replace("0.01,", "0.01,x", 1), "not a row of numbers"),
        (lambda s: s.replace("\n0.002,1,-2\n", "\n0.002,1\n"), "fields"),
        (lambda s: s.replace("\n0.0030000000000000001,", "\n0.0025,"), "grid"),
        (lambda s: s.replace("\n0.0040000000000000001,", "\n0.001,"), "does not increase"),
    ],
)
def test_damage_is_found_and_located(tmp_path, damage, problem):
    out = record(tmp_path, close=False)
    trace = out / "trace.csv"
    text = trace.read_text()
    trace.write_text(damage(text))
    report = verify_recording(out)
    assert not report.intact
    assert any(problem in p for p in report.problems), report.problems


def test_a_closed_recording_that_changed_fails_its_checksum(tmp_path):
    out = record(tmp_path)
    trace = out / "trace.csv"
    trace.write_text(trace.read_text().replace("\n0.002,1,-2\n", "\n0.002,1.5,-2\n"))
    report = verify_recording(out)
    assert not report.intact
    assert any("checksum" in p for p in report.problems)


def test_recorder_refuses_a_folder_that_is_not_a_run(tmp_path):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="out"):
        LiveRecorder(out, COLUMNS, 1e-3, "", {})
    assert (out / "notes.txt").read_text() == "mine"
