"""``cartseesaw --help`` stays light: no NumPy, SciPy or numba for help or a usage error."""

import os
import subprocess
import sys
from pathlib import Path

HEAVY = ("numpy", "scipy", "numba", "matplotlib")

CHECK = """
import contextlib, io, sys
from cartseesaw.cli import main
from cartseesaw.cli import SUBCOMMAND_MODULES  # every module that registers commands
with contextlib.redirect_stdout(io.StringIO()) as out:
    codes = [main(["--help"]), main(["simulate", "--help"]), main(["montecarlo", "--help"]),
             main(["reproduce", "--help"]), main(["lab", "--help"])]
import cartseesaw
print(codes, len(out.getvalue()) > 1000, sorted(m for m in {heavy} if m in sys.modules))
"""


def test_help_imports_no_numerical_library():
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2] / "src")}
    code = CHECK.format(heavy=repr(set(HEAVY)))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=60, check=True)  # fmt: skip
    assert proc.stdout.strip() == "[0, 0, 0, 0, 0] True []", proc.stdout + proc.stderr


def test_cartseesaw_exports_still_resolve_lazily():
    import cartseesaw

    assert "simulate" in dir(cartseesaw) and "simulate" in cartseesaw.__all__
    assert cartseesaw.simulate.__module__.startswith("cartseesaw.sim")
    assert cartseesaw.CartSeesawError.__name__ == "CartSeesawError"
    for name in cartseesaw.__all__:
        assert getattr(cartseesaw, name) is not None
    try:
        cartseesaw.no_such_name  # noqa: B018
    except AttributeError as exc:
        assert "no_such_name" in str(exc)
    else:
        raise AssertionError("unknown attribute resolved")
