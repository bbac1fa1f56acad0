"""The lab sheets: the student version carries no answers, and checkpoints can fail."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
COURSEWARE = ROOT / "courseware"
jupytext = pytest.importorskip("jupytext", reason="the docs extra: pip install -e '.[docs]'")
pytest.importorskip("nbclient", reason="the docs extra: pip install -e '.[docs]'")


def _load(name):
    spec = importlib.util.spec_from_file_location(name, COURSEWARE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


make_student = _load("make_student")
run_sheets = _load("run_sheets")
SHEETS = make_student.sheet_paths(COURSEWARE)


def test_there_are_six_sheets_and_each_has_answers_stubs_and_checkpoints():
    assert len(SHEETS) >= 6
    for path in SHEETS:
        nb = jupytext.read(path, fmt="md:myst")
        tags = [make_student.tags(c) for c in nb.cells]
        assert any("answer" in t for t in tags), path
        assert any("student" in t for t in tags), path
        text = path.read_text()
        assert text.count("# Checkpoint") >= 3, path
        assert "**Objectives.**" in text and "## Pre-lab questions" in text, path


def test_student_version_has_no_answers(tmp_path):
    written = make_student.make_student(tmp_path)
    assert [p.name for p in written] == [p.name for p in SHEETS]
    assert (tmp_path / "labcheck.py").exists()
    assert make_student.check_student(tmp_path) == []
    for teacher, student in zip(SHEETS, written, strict=True):
        cells = jupytext.read(teacher, fmt="md:myst").cells
        answers = [c.source for c in cells if "answer" in make_student.tags(c)]
        shared = "\n".join(c.source for c in cells if "answer" not in make_student.tags(c))
        student_text = student.read_text()
        for answer in answers:
            # every answer cell's own lines are gone (lines it shares with a stub may stay)
            lines = [ln for ln in answer.splitlines() if len(ln.strip()) > 25]
            own = [ln for ln in lines if ln not in shared]
            assert own, f"{teacher}: an answer cell with nothing of its own"
            left = [ln for ln in own if ln in student_text]
            assert not left, f"{teacher}: answer lines left in the student version: {left}"
        nb = jupytext.read(student, fmt="md:myst")
        stubs = [c for c in nb.cells if "student" in make_student.tags(c)]
        assert stubs and all("remove-cell" not in make_student.tags(c) for c in stubs)
        assert "TODO" in student_text and "Student version" in student_text


def test_check_flags_a_teacher_folder():
    assert make_student.main(["--check", str(COURSEWARE)]) == 1


@pytest.mark.slow
@pytest.mark.parametrize("sheet", SHEETS, ids=lambda p: p.stem)
def test_student_sheet_runs_up_to_its_first_unanswered_checkpoint(sheet, tmp_path):
    make_student.make_student(tmp_path, [sheet])
    ok, _, error = run_sheets.run_sheet(tmp_path / sheet.name)
    assert not ok
    number = int(sheet.name[:2])
    # everything before the first checkpoint ran; it stopped there, naming the task
    assert "TaskNotDone" in error and f"task {number}.1 is not done yet" in error, error[-500:]


@pytest.mark.slow
def test_a_wrong_finding_fails_its_checkpoint(tmp_path):
    sheet = (COURSEWARE / "01_modelling.md").read_text()
    right = "k_per_rad = 0.1568 / DEG  # N·m per degree, times degrees per radian"
    assert right in sheet
    (tmp_path / "01_modelling.md").write_text(sheet.replace(right, "k_per_rad = 0.1568"))
    (tmp_path / "labcheck.py").write_text((COURSEWARE / "labcheck.py").read_text())
    ok, _, error = run_sheets.run_sheet(tmp_path / "01_modelling.md")
    assert not ok
    assert "AssertionError" in error and "is not the preset's k" in error


def test_ruff_docstring_rules_cover_src_and_courseware():
    # pyproject.toml selects the D rules (numpy convention): a missing public docstring fails
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "ruff",
            "check",
            "src",
            "courseware",
            "docs/conf.py",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout + done.stderr
