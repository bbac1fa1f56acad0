#!/usr/bin/env bash
# Packaging smoke test: build the sdist and the wheel, install the wheel into a fresh venv, and
# run `cartseesaw reproduce` and `cartseesaw lab` from it, in a folder with no checkout.
#
# The venv uses --system-site-packages: NumPy, SciPy, numba, matplotlib and FastAPI (~300 MB of
# wheels) come from the CI interpreter instead of being downloaded again, which keeps this under
# ~2 minutes and offline-safe. What is under test is our wheel (its modules, package data, entry
# point and dependency metadata): it is installed into the venv itself, `pip check` verifies its
# requirements resolve, and the script fails if `cartseesaw` is imported from anywhere but the
# venv (an editable checkout on the system path must not leak in).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
lab_pid=""
cleanup() {
  if [ -n "$lab_pid" ]; then kill "$lab_pid" 2>/dev/null || true; wait "$lab_pid" 2>/dev/null || true; fi
  rm -rf "$work"
}
trap cleanup EXIT
say() { echo "wheel_smoke: $*" >&2; }

say "building sdist and wheel"
if ! python3 -m build --outdir "$work/dist" "$root" >"$work/build.log" 2>&1; then
  cat "$work/build.log" >&2; exit 1
fi
wheel="$(ls "$work"/dist/cartseesaw-*.whl)"
ls "$work"/dist/cartseesaw-*.tar.gz >/dev/null
version="$(python3 -c "import sys; sys.path.insert(0, '$root/src'); import cartseesaw; print(cartseesaw.__version__)")"
case "$(basename "$wheel")" in
  "cartseesaw-$version-"*) ;;
  *) say "wheel $(basename "$wheel") does not carry version $version"; exit 1 ;;
esac

say "installing $(basename "$wheel") into a fresh venv"
python3 -m venv --system-site-packages "$work/venv"
py="$work/venv/bin/python"
"$py" -m pip install -q --no-index --no-deps --force-reinstall "$wheel"
# pip check also reports unrelated system packages; only cartseesaw's requirements matter here.
if "$py" -m pip check 2>&1 | grep -i '^cartseesaw '; then say "unmet requirements"; exit 1; fi
mkdir "$work/elsewhere" && cd "$work/elsewhere"  # no checkout below or above this folder
export PYTHONPATH=""
"$py" -c "
import sys, cartseesaw
assert cartseesaw.__file__.startswith(sys.prefix), cartseesaw.__file__
assert cartseesaw.__version__ == '$version'
"
test "$("$work/venv/bin/cartseesaw" --version)" = "cartseesaw $version"

# One experiment by default (the full command runs the same code on all five, ~1 min more);
# WHEEL_SMOKE_FULL=1 runs the full `cartseesaw reproduce`.
only=(--only transfer)
if [ "${WHEEL_SMOKE_FULL:-0}" = 1 ]; then only=(); fi
say "cartseesaw reproduce ${only[*]:-(all experiments)}"
"$work/venv/bin/cartseesaw" reproduce "${only[@]}" --out "$work/paper" >"$work/reproduce.log" 2>&1 \
  || { cat "$work/reproduce.log" >&2; exit 1; }
test -s "$work/paper/report.html" && test -s "$work/paper/transfer/figure.png"

say "cartseesaw lab: GET / and a static file"
port="$("$py" -c "import socket; s = socket.socket(); s.bind(('127.0.0.1', 0)); print(s.getsockname()[1])")"
"$work/venv/bin/cartseesaw" lab --port "$port" >"$work/lab.log" 2>&1 &
lab_pid=$!
"$py" - "$port" <<'PY' || { cat "$work/lab.log" >&2; exit 1; }
import sys, time, urllib.request
base = f"http://127.0.0.1:{sys.argv[1]}"
deadline = time.monotonic() + 60
while True:
    try:
        page = urllib.request.urlopen(base + "/", timeout=5).read().decode()
        break
    except OSError:
        if time.monotonic() > deadline:
            raise
        time.sleep(0.3)
assert "/static/app.js" in page, page[:200]
js = urllib.request.urlopen(base + "/static/app.js", timeout=5).read()
assert len(js) > 1000
PY
say "ok: wheel and sdist build, the installed wheel runs reproduce and serves the lab"
