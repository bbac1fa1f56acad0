import json

import pytest

from cartseesaw.cli import main
from cartseesaw.io.runfolder import read_trace


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_design_lqr_json(capsys):
    code, out, _ = run_cli(capsys, "design", "lqr", "--q", "100,1,10,100", "--r", "1", "--json")
    assert code == 0
    data = json.loads(out)
    assert set(data) >= {"K", "closed_loop_poles", "damping"}
    assert len(data["K"]) == 4 and len(data["closed_loop_poles"]) == 4
    assert all(len(p) == 2 and p[0] < 0 for p in data["closed_loop_poles"])
    assert data["K"][0] == pytest.approx(50.1556, rel=1e-4)


def test_design_lqr_discrete_and_at(capsys):
    code, out, _ = run_cli(
        capsys,
        "design",
        "lqr",
        "--q",
        "100,1,10,100",
        "--r",
        "1",
        "--at",
        "0.06",
        "--discrete",
        "--json",
    )
    assert code == 0
    data = json.loads(out)
    assert data["discrete"] and data["r_star"] == 0.06
    assert all(abs(complex(*p)) < 1 for p in data["closed_loop_poles"])


def test_design_place_json(capsys):
    code, out, _ = run_cli(capsys, "design", "place", "--poles=-3+3j,-3-3j,-4+10j,-4-10j", "--json")
    assert code == 0
    data = json.loads(out)
    assert sorted(round(p[0], 6) for p in data["closed_loop_poles"]) == [-4, -4, -3, -3]
    code, out2, _ = run_cli(capsys, "design", "place", "--gamma", "2088,840,182,14", "--json")
    assert code == 0
    assert json.loads(out2)["K"] == pytest.approx(data["K"], rel=1e-8)


def test_design_human_output(capsys):
    code, out, _ = run_cli(capsys, "design", "check", "--gains", "6.73,2.23,-0.38,-0.16")
    assert code == 0
    assert "stable" in out and "ζ = 0.0028" in out


@pytest.mark.parametrize(
    "argv,match",
    [
        (["design", "check", "--gains=-6.73,2.23,-0.38,-0.16"], "stabilise"),
        (["design", "check", "--gains", "nan,1,1,1"], "finite"),
        (["design", "lqr", "--q", "1,-1,1,1", "--r", "1"], "positive semi-definite"),
        (["design", "lqr", "--r", "0"], "r: got 0.0"),
        (["design", "lqr", "--r=-1"], "r: got -1.0"),
        (["design", "place", "--poles=-1,-2,-3,0.5"], "left half-plane"),
        (["design", "place", "--gamma", "1,1,1,1"], "Hurwitz"),
        (["simulate", "--controller", "paper-lq"], "did you mean 'paper-lqr'"),
        (["simulate", "--controller", "paper-lqr", "--q", "1,1,1,1"], "LQR weights"),
        (
            ["simulate", "--controller", "paper-lqr", "--set", "gains=[-6.73,2.23,-0.38,-0.16]"],
            "stabilise",
        ),
        (["experiment", "run", "fig99"], "did you mean 'fig9'"),
        (["experiment", "run", "fig9", "--controller", "nope"], "a controller of fig9"),
    ],
)
def test_bad_input_is_one_line_exit_2(capsys, argv, match):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("cartseesaw: error:")]
    assert len(lines) == 1 and match in lines[0]


def test_simulate_every_new_controller_with_q_r(capsys):
    for name in (
        "paper-lqr",
        "paper-supervisory",
        "lqr",
        "lqr-ff",
        "supervisory-smooth",
        "pid",
        "place",
    ):
        code, out, _ = run_cli(
            capsys,
            "simulate",
            "--controller",
            name,
            "--x0",
            "0.03,0,0,0",
            "--duration",
            "1",
            "--json",
        )
        assert code == 0, name
        assert json.loads(out)["status"] == "ok"
    code, out, _ = run_cli(
        capsys,
        "simulate",
        "--controller",
        "lqr-ff",
        "--q",
        "1000,1,10,100",
        "--r",
        "0.5",
        "--duration",
        "1",
        "--json",
    )
    assert code == 0


def test_experiment_list(capsys):
    code, out, _ = run_cli(capsys, "experiment", "list")
    assert code == 0
    assert "fig9" in out and "fig10" in out and "fig11" in out
    code, out, _ = run_cli(capsys, "experiment", "list", "--json")
    assert [e["name"] for e in json.loads(out)][:3] == ["fig9", "fig10", "fig11"]


def test_experiment_run_writes_run_folders(capsys, tmp_path):
    out_dir = tmp_path / "f9"
    code, out, _ = run_cli(
        capsys,
        "experiment",
        "run",
        "fig9",
        "--controller",
        "paper-lqr",
        "--controller",
        "lqr-ff",
        "--out",
        str(out_dir),
        "--trace-step",
        "10",
    )
    assert code == 0
    assert "paper-lqr" in out and "+16.014" in out
    for label in ("paper-lqr", "lqr-ff"):
        d = out_dir / label
        assert {p.name for p in d.iterdir()} == {
            "trace.csv",
            "metrics.json",
            "scenario.toml",
            "meta.json",
        }
        trace = read_trace(d / "trace.csv")
        assert trace["t"][1] == pytest.approx(0.01)  # every 10th sample
        metrics = json.loads((d / "metrics.json").read_text())
        assert metrics["status"] == "ok"
    assert (out_dir / "figure.png").read_bytes()[:4] == b"\x89PNG"
    # refuses to clobber, then overwrites when asked
    code, _, err = run_cli(
        capsys, "experiment", "run", "fig9", "--controller", "lqr-ff", "--out", str(out_dir)
    )
    assert code == 2 and "--overwrite" in err
    code, _, _ = run_cli(
        capsys,
        "experiment",
        "run",
        "fig9",
        "--controller",
        "lqr-ff",
        "--out",
        str(out_dir),
        "--overwrite",
    )
    assert code == 0
    assert not (out_dir / "paper-lqr").exists()


@pytest.mark.slow
def test_reproduce_writes_everything(capsys, tmp_path):
    out_dir = tmp_path / "paper"
    code, out, err = run_cli(capsys, "reproduce", "--out", str(out_dir), "--trace-step", "20")
    assert code == 0
    assert "[6/6]" in err
    assert "[holds]" in out and "FAILS" not in out
    for exp in ("fig9", "fig10", "fig11", "transfer", "saturation", "constrained"):
        assert (out_dir / exp / "figure.png").exists()
        paper = exp != "constrained"  # constrained compares mpc with the improved controllers
        assert (out_dir / exp / ("paper-lqr" if paper else "lqr-ff") / "trace.csv").exists()
        assert (out_dir / exp / "paper_view.png").exists() == paper  # the paper's view leads
    html = (out_dir / "report.html").read_text()
    # paper view + improved per paper experiment, one figure for constrained
    assert html.count("data:image/png;base64,") == 11
    assert html.index("Paper view") < html.index("The improved controllers in detail")
    assert "src='http" not in html and 'src="http' not in html  # self-contained
    assert "stabilise the corrected model" in html
    summary = json.loads((out_dir / "summary.json").read_text())
    assert all(f["passed"] for f in summary["findings"])
    assert summary["experiments"]["fig9"]["paper-supervisory"]["switch_count"] > 100
    keys = [f["key"] for f in summary["findings"]]
    assert keys[-2:] == ["saturation", "constrained"] and "best_improved" in keys
    sat = summary["experiments"]["saturation"]
    assert sat["supervisory-smooth"]["peak_force"] <= 0.15
    assert sat["paper-lqr"]["max_abs_r"] >= 0.12  # the paper's LQR ends on the end stop


@pytest.mark.slow
def test_reproduce_in_parallel_processes_matches_in_process(capsys, tmp_path):
    argv = ["reproduce", "--only", "transfer", "--only", "fig9", "--json"]
    code, out_serial, err = run_cli(capsys, *argv, "--jobs", "1")
    assert code == 0
    # progress on stderr, one line per experiment, so stdout stays clean JSON
    assert err.startswith("reproduce: 2 experiments, 14 simulations")
    assert "[1/2] fig9: 7 controllers" in err and "s left" in err
    assert "[2/2] transfer: 7 controllers" in err
    code, out_parallel, err = run_cli(capsys, *argv, "--jobs", "2")
    assert code == 0
    assert err.count("controllers, ") == 2 and "[2/2]" in err
    serial, parallel = json.loads(out_serial), json.loads(out_parallel)
    assert list(parallel["experiments"]) == ["fig9", "transfer"]
    assert parallel["experiments"] == serial["experiments"]  # bit-for-bit the same metrics
