#!/usr/bin/env bash
# The test command of README.md: every test, including those that need outside programs,
# which this script installs when they are absent (Debian packages, so root and apt):
#   * Chromium, for the HTML report's headless-browser check;
#   * a one-node Slurm (scripts/slurm-up.sh), for the job-array test; stopped on exit;
#   * a Python venv (target/python-venv) with the Gymnasium package built from python/
#     (`pip install ./python`, the wheel build through maturin) and pytest.
# Tests that need them are #[ignore]d in a plain `cargo test` and run here with
# --include-ignored, so a missing program fails loudly instead of skipping quietly.
set -euo pipefail
cd "$(dirname "$0")/.."

need_packages=()
command -v chromium >/dev/null || need_packages+=(chromium)
if ((${#need_packages[@]})); then
    if [[ $(id -u) -ne 0 ]]; then
        echo "scripts/test.sh: install ${need_packages[*]} (Debian packages) or run as root" >&2
        exit 1
    fi
    echo "scripts/test.sh: installing ${need_packages[*]}" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need_packages[@]}" >/dev/null
fi
export FARM_CHROMIUM="${FARM_CHROMIUM:-$(command -v chromium)}"

if [[ -z "${SLURM_CONF:-}" ]]; then
    export FARM_SLURM_STATE="${FARM_SLURM_STATE:-$(mktemp -d /tmp/farm-slurm.XXXXXX)}"
    trap 'scripts/slurm-down.sh' EXIT
    scripts/slurm-up.sh
    export SLURM_CONF="$FARM_SLURM_STATE/slurm.conf"
fi

cargo test --release --no-fail-fast -- --include-ignored

# The Python package: built as a user builds it, then its tests against this build's
# farm binary.
venv=target/python-venv
[[ -x $venv/bin/python ]] || python3 -m venv "$venv"
# tensorboard: its own event reader checks `farm export tensorboard`.
"$venv/bin/pip" install --quiet --disable-pip-version-check ./python pytest tensorboard
FARM_BIN="$(realpath "${CARGO_TARGET_DIR:-target}")/release/farm" \
    "$venv/bin/python" -m pytest -q python/tests
