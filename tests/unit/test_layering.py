import subprocess
import sys

OPTIONAL = ["matplotlib", "gymnasium", "fastapi", "uvicorn", "nidaqmx", "dask", "distributed"]


def test_core_import_loads_no_optional_dependency():
    code = (
        "import sys, cartseesaw, cartseesaw.scenario, cartseesaw.sim; "
        f"print([m for m in {OPTIONAL!r} if m in sys.modules])"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "[]"
