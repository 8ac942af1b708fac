#!/usr/bin/env bash
# Build the wheel, install it into a fresh virtual environment outside the source tree,
# and run the main job and a smoke of each command line from there: the package must
# work as users install it, not only as an editable checkout.
#
#   bash scripts/check_wheel.sh            (uses python3; PY=... to choose another)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-python3}
work=$(mktemp -d "${TMPDIR:-/tmp}/manctl-wheel.XXXXXX")
trap 'rm -rf "$work"' EXIT

"$PY" -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet --upgrade pip
"$work/venv/bin/python" -m pip wheel --quiet --no-deps -w "$work/dist" .
rm -rf build ./*.egg-info
"$work/venv/bin/python" -m pip install --quiet "$work"/dist/manctl-*.whl

mkdir "$work/run"
cd "$work/run"              # nothing of the checkout is importable from here
export SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy PYGAME_HIDE_SUPPORT_PROMPT=1 MPLBACKEND=Agg
bin="$work/venv/bin"
where=$("$bin/python" -c 'import hoid, sys; sys.stdout.write(hoid.__file__)')
case "$where" in "$work"/venv/*) ;; *) echo "hoid imported from $where, not the wheel" >&2; exit 1 ;; esac

for cli in manctl-hoid manctl-experiment manctl-analysis; do
  "$bin/$cli" --version
  "$bin/$cli" --help >/dev/null
done
"$bin/python" -m hoid demo --protocol smoke >/dev/null
# each command on its own: a failure of either fails the check
"$bin/python" -m experiment plan --protocol bentinck2020 --subject S01 >/dev/null
"$bin/python" -m experiment latin-square 4 --labels SI-t,SI-td,DI-t,DI-td >/dev/null
"$bin/python" - <<'PY'
from hoid.identify.registry import available_methods, get_method
from hoid.protocol import available_protocols, load_protocol
assert {"bentinck2020", "smoke", "vanderel2016"} <= set(available_protocols())
for name in available_protocols():
    load_protocol(name)
for m in available_methods():
    get_method(m)
print("wheel: protocols", ", ".join(available_protocols()), "| methods", ", ".join(available_methods()))
PY
# the main job: virtual-operator session -> analysis with every method -> report
"$bin/python" -m analysis demo --out "$work/run/demo" | tail -n 2
report=$(find "$work/run/demo" -name report.html | head -n 1)
test -s "$report"
echo "wheel check passed"
