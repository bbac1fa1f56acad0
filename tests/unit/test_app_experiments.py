from cartseesaw.app.experiments import REPORT_NAME, ExperimentJob, reproduce_argv


def test_report_files_are_confined_to_the_jobs_folder(tmp_path):
    job = ExperimentJob()
    try:
        job.out.mkdir(parents=True)
        (job.out / REPORT_NAME).write_text("<html></html>")
        (job.out / "figs").mkdir()
        (job.out / "figs" / "fig9.png").write_bytes(b"png")
        secret = job.folder / "secret.txt"
        secret.write_text("no")
        assert job.file(REPORT_NAME) is None  # not finished yet
        job.state = "done"
        assert job.file(REPORT_NAME) == (job.out / REPORT_NAME).resolve()
        assert job.file("figs/fig9.png") is not None
        for bad in ("../secret.txt", "/etc/passwd", "figs/../../secret.txt", "figs", "nope.html"):
            assert job.file(bad) is None, bad
        (job.out / "link").symlink_to(secret)
        assert job.file("link") is None
    finally:
        job.close()  # no process was started
    assert not job.folder.exists()


def test_reproduce_argv_is_what_the_command_line_parses(tmp_path):
    from cartseesaw.cli import build_parser
    from cartseesaw.cli.experiments import run_reproduce

    args = build_parser().parse_args(reproduce_argv(tmp_path / "out", ("fig9", "fig11")))
    assert args.func is run_reproduce
    assert args.out == str(tmp_path / "out")
    assert args.only == ["fig9", "fig11"]
