#!/usr/bin/env bash
# The TensorBoard screenshot of docs/REPORTING.md, taken in a real browser: a small
# Pendulum sweep (experiments/diag.json) run with `farm run --tensorboard`, served by
# `tensorboard --logdir`, photographed by headless Chromium (Debian's `chromium`).
#
#   scripts/tensorboard_screenshot.sh [OUT.png]     (default docs/figures/tensorboard.png)
#
# Needs the venv scripts/test.sh makes (target/python-venv, with tensorboard) and a
# release build. TensorBoard draws its charts with WebGL, which headless Chromium lacks:
# `forceSVG=true` asks for its SVG renderer.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs/figures/tensorboard.png}
farm=target/release/farm
venv=target/python-venv
[[ -x $venv/bin/tensorboard ]] || { echo "no $venv/bin/tensorboard: run scripts/test.sh first" >&2; exit 2; }
browser=${FARM_CHROMIUM:-$(command -v chromium || true)}
[[ -n $browser ]] || { echo "no chromium: apt-get install chromium" >&2; exit 2; }
cargo build --release --quiet
work=$(mktemp -d)
trap 'kill "${server:-0}" 2>/dev/null || true; rm -rf "$work"' EXIT
"$farm" run experiments/diag.json --db "$work/diag.sqlite" --quiet --tensorboard "$work/tb"
port=$((20000 + RANDOM % 20000))
"$venv/bin/tensorboard" --logdir "$work/tb" --port "$port" > "$work/tensorboard.log" 2>&1 &
server=$!
# Until TensorBoard has loaded every run (its first load is in the background).
for _ in $(seq 90); do
    tags=$(curl -sf "http://localhost:$port/data/plugin/scalars/tags" || true)
    [[ $(grep -o '"diag/[^"]*": {' <<< "$tags" | wc -l) == 6 && $tags == *train/qf1_loss* ]] && break
    sleep 1
done
sleep 20
filter='train%2Fapprox_kl%7Ctrain%2Fclip_fraction%7Ctrain%2Fexplained_variance%7Cepisode%2Freturn'
"$browser" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --user-data-dir="$work/chromium" --window-size=1400,1000 --virtual-time-budget=20000 \
    --screenshot="$out" "http://localhost:$port/?forceSVG=true&tagFilter=$filter#timeseries" \
    2> "$work/chromium.log"
echo "wrote $out"
