"""Chunk integrity on --resume: index, plan hash and checksum are verified, bad chunks rerun."""

import concurrent.futures as cf
import shutil
import threading
import time

import numpy as np
import pytest

from cartseesaw.sweep.executor import (
    InProcessExecutor,
    Pool,
    check_chunk,
    chunk_path,
    open_pool,
    plan_hash,
    run_chunks,
)

DIGEST = plan_hash({"kind": "test", "n": 4})


def square(task):
    return {"index": np.array([task]), "value": np.array([float(task) ** 2])}


@pytest.fixture(params=["threads", "in process"])
def pool(request):
    make = (
        (lambda: cf.ThreadPoolExecutor(max_workers=1))
        if request.param == "threads"
        else (InProcessExecutor)
    )
    p = Pool(make, lambda: None, request.param, in_process=request.param == "in process")
    yield p
    p.close()


def test_the_default_pool_runs_chunks_in_this_process(tmp_path):
    with open_pool() as p:
        assert p.in_process and p.label.startswith("in process")
        results = run_chunks(square, list(range(5)), tmp_path, p)
    assert [float(r["value"][0]) for r in results] == [0.0, 1.0, 4.0, 9.0, 16.0]
    assert len(list(tmp_path.glob("chunk_*.npz"))) == 5


def test_aborting_the_in_process_pool_does_not_wait_for_the_running_chunk():
    started = threading.Event()
    ex = InProcessExecutor()
    running = ex.submit(lambda: (started.set(), time.sleep(5.0)))
    queued = ex.submit(square, 3)
    assert started.wait(10.0)
    t = time.monotonic()
    ex.shutdown(wait=False, cancel_futures=True)
    assert time.monotonic() - t < 1.0
    assert queued.cancelled() and not running.done()
    with pytest.raises(RuntimeError, match="closed"):
        ex.submit(square, 1)


def run(folder, pool, resume=False, digest=DIGEST):
    calls, notes = [], []

    def fn(task):
        calls.append(task)
        return square(task)

    results = run_chunks(
        fn, list(range(4)), folder, pool, resume=resume, digest=digest, notify=notes.append
    )
    assert [float(r["value"][0]) for r in results] == [0.0, 1.0, 4.0, 9.0]
    return sorted(calls), notes


def test_sound_chunks_are_reused_and_the_count_is_said(tmp_path, pool):
    run(tmp_path, pool)
    calls, notes = run(tmp_path, pool, resume=True)
    assert calls == []
    assert notes == ["resume: reused 4 of 4 chunks, computing 0"]


def test_a_valid_chunk_copied_over_another_is_recomputed(tmp_path, pool):
    run(tmp_path, pool)
    shutil.copyfile(chunk_path(tmp_path, 0), chunk_path(tmp_path, 1))
    assert check_chunk(tmp_path, 1, DIGEST)[1] == "it holds chunk 0, not chunk 1 (copied over?)"
    calls, notes = run(tmp_path, pool, resume=True)
    assert calls == [1]
    assert "chunk 1 (chunk_00001.npz) is bad: it holds chunk 0" in notes[0]
    assert notes[-1] == "resume: reused 3 of 4 chunks, computing 1"
    assert check_chunk(tmp_path, 1, DIGEST)[1] is None  # rewritten, sound again


def test_a_truncated_chunk_is_recomputed(tmp_path, pool):
    run(tmp_path, pool)
    path = chunk_path(tmp_path, 2)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    result, problem = check_chunk(tmp_path, 2, DIGEST)
    assert result is None and problem.startswith("unreadable (BadZipFile")
    calls, notes = run(tmp_path, pool, resume=True)
    assert calls == [2] and "chunk 2" in notes[0] and "truncated" in notes[0]


def test_changed_contents_fail_the_checksum(tmp_path, pool):
    run(tmp_path, pool)
    path = chunk_path(tmp_path, 3)
    with np.load(path) as data:
        saved = {k: data[k] for k in data.files}
    saved["value"] = saved["value"] + 1.0  # same index and plan, other numbers
    np.savez(path.with_suffix(".tmp.npz"), **saved)
    path.with_suffix(".tmp.npz").replace(path)
    assert check_chunk(tmp_path, 3, DIGEST)[1] == "checksum mismatch (contents changed)"
    assert run(tmp_path, pool, resume=True)[0] == [3]


def test_a_chunk_of_another_plan_is_recomputed(tmp_path, pool):
    run(tmp_path, pool, digest=plan_hash({"kind": "other"}))
    calls, notes = run(tmp_path, pool, resume=True)
    assert calls == [0, 1, 2, 3]
    assert all("another plan" in n for n in notes[:4])


def test_a_chunk_without_an_integrity_record_is_recomputed(tmp_path, pool):
    tmp_path.mkdir(exist_ok=True)
    np.savez(chunk_path(tmp_path, 0), **square(0))  # the format before integrity records
    assert check_chunk(tmp_path, 0, DIGEST)[1].startswith("no integrity record")
