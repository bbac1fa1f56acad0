"""numba's cache folder is keyed on the package's sources: an edit of an inlined callee counts."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import cartseesaw
from cartseesaw import _numba_cache

PACKAGE = Path(cartseesaw.__file__).resolve().parent

CALLEE = """
from numba import njit


@njit(inline="always")
def gain():
    return {gain}
"""
CALLER = """
from numba import njit

from ._probe_callee import gain


@njit(cache=True)
def scaled(x):
    return gain() * x
"""
PROBE = (
    "import cartseesaw, numba; from cartseesaw._probe_caller import scaled; "
    "print(scaled(1.5), numba.config.CACHE_DIR, cartseesaw.NUMBA_CACHE_FOLDER)"
)


@pytest.fixture
def package_copy(tmp_path):
    """A copy of the package with a jitted caller that inlines a callee from another module."""
    root = tmp_path / "site"
    shutil.copytree(PACKAGE, root / "cartseesaw", ignore=shutil.ignore_patterns("__pycache__"))
    (root / "cartseesaw" / "_probe_callee.py").write_text(CALLEE.format(gain=2.0))
    (root / "cartseesaw" / "_probe_caller.py").write_text(CALLER)
    return root


def probe(root, cache_home, **env):
    clean = {
        k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", _numba_cache.MARKER)
    }
    clean.update(PYTHONPATH=str(root), XDG_CACHE_HOME=str(cache_home), **env)
    done = subprocess.run(
        [sys.executable, "-c", PROBE], env=clean, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    value, cache_dir, folder = done.stdout.split()
    return float(value), cache_dir, folder


def index_files(folder):
    return sorted(p.name for p in Path(folder).rglob("*.nbi"))


@pytest.mark.slow  # four fresh interpreters that import cartseesaw and compile a small function
def test_an_edit_of_an_inlined_callee_takes_effect(package_copy, tmp_path):
    cache_home = tmp_path / "cache"
    value, cache_dir, folder = probe(package_copy, cache_home)
    assert value == 3.0
    assert cache_dir == folder
    assert Path(folder).parent == cache_home / "cartseesaw" / "numba"
    assert Path(folder).name == _numba_cache.source_hash(package_copy / "cartseesaw")
    assert any(name.startswith("_probe_caller.scaled-") for name in index_files(folder))
    assert probe(package_copy, cache_home) == (value, cache_dir, folder)  # a cache hit

    # Only the callee changes: numba's own check (the caller's file) would load 3.0 again.
    (package_copy / "cartseesaw" / "_probe_callee.py").write_text(CALLEE.format(gain=5.0))
    value, cache_dir, new_folder = probe(package_copy, cache_home)
    assert value == 7.5
    assert new_folder != folder and cache_dir == new_folder
    assert any(name.startswith("_probe_caller.scaled-") for name in index_files(new_folder))


@pytest.mark.slow
def test_a_numba_cache_dir_the_user_set_is_kept(package_copy, tmp_path):
    mine = tmp_path / "my-numba-cache"
    value, cache_dir, folder = probe(package_copy, tmp_path / "cache", NUMBA_CACHE_DIR=str(mine))
    assert value == 3.0
    assert cache_dir == str(mine) and folder == "None"
    assert index_files(mine)
    # The user's folder is numba's own scheme, keyed on the caller's file only: stale code stays.
    (package_copy / "cartseesaw" / "_probe_callee.py").write_text(CALLEE.format(gain=5.0))
    stale, _, _ = probe(package_copy, tmp_path / "cache", NUMBA_CACHE_DIR=str(mine))
    assert stale == 3.0


def test_the_hash_covers_every_source_file(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    before = _numba_cache.source_hash(pkg)
    assert len(before) == _numba_cache.HASH_CHARS
    assert _numba_cache.source_hash(pkg) == before
    (pkg / "sub" / "b.py").write_text("y = 3\n")
    assert _numba_cache.source_hash(pkg) != before
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    assert _numba_cache.source_hash(pkg) == before
    (pkg / "c.txt").write_text("not a source")
    assert _numba_cache.source_hash(pkg) == before


@pytest.mark.parametrize("cached", [False, True])
def test_simulate_says_in_one_line_when_it_compiles(monkeypatch, capsys, cached):
    from cartseesaw.cli import main

    monkeypatch.setattr(_numba_cache, "is_cached", lambda dispatcher: cached)
    assert main(["simulate", "--duration", "0.01"]) == 0
    err = capsys.readouterr().err
    if cached:
        assert err == ""
    else:
        assert err == f"cartseesaw: {_numba_cache.COMPILING_NOTICE}\n"
        assert "compiling kernels (first run only)" in err


def test_a_dispatcher_never_compiled_here_is_not_cached():
    from numba import njit

    @njit(cache=False)
    def never(x):
        return x

    assert _numba_cache.is_cached(never) is None  # no cache at all: unknown, no notice
