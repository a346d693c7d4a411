#!/usr/bin/env bash
# Grow the suite's CCO baselines with svVascularize, in a virtual environment of its own as a
# user would install it (bench/.svv-venv, gitignored), one tissue after another, niced:
#
#   bash bench/svv_suite.sh [NAME ...]        # default: every suite tissue
#
# Writes bench/results/suite/NAME/svv-tree.csv (or $SAVO_SUITE_RESULTS/NAME/...) (+ .json: svv's version and timings), the
# trees `savo bench --quality --suite` compares with. Seed 1 for every tissue.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(dirname "$here")"
export PYTHONPATH="$repo${PYTHONPATH:+:$PYTHONPATH}"
py="${SAVO_PYTHON:-$repo/.venv/bin/python}"
[ -x "$py" ] || py="$(command -v python)"
venv="$here/.svv-venv"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q svv==0.0.57 svv-accelerated==0.0.57
fi
out="${SAVO_SUITE_RESULTS:-$here/results/suite}"
names=("$@")
[ ${#names[@]} -gt 0 ] || names=($(cd "$repo" && "$py" -c "from savo_gui.commands.suite import SUITE; print(' '.join(SUITE))"))
(cd "$repo" && "$py" "$here/suite_inputs.py" "$out" "${names[@]}")
for name in "${names[@]}"; do
    n_end=$(cd "$repo" && "$py" -c "from savo_gui.commands.suite import SUITE; print(SUITE['$name'].n_end)")
    echo "== $name: $n_end terminals"
    nice -n 5 "$venv/bin/python" "$here/svv_grow.py" "$out/$name/svv-input.npz" "$n_end" 1 \
        "$out/$name/svv-tree.csv" 2> "$out/$name/svv-grow.log"
done
