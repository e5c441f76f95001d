#!/usr/bin/env bash
# The numerics check on ARM: cross-builds farm for aarch64 Linux, runs the fingerprints
# of tests/numerics.rs under qemu-user with FARM_SIMD=neon and FARM_SIMD=scalar (each must
# give tests/fingerprints.txt, the same bits as every x86 path), then `farm verify` of a
# committed store's sample under NEON. Run it whenever the numerics change; CI does not
# (emulation is slow). Needs root for apt and rustup's aarch64 standard library.
#
#   scripts/aarch64_check.sh                       # paper.sqlite, one job per group
#   STORE=results/pendulum.sqlite SAMPLE=3 scripts/aarch64_check.sh
set -euo pipefail
cd "$(dirname "$0")/.."

target=aarch64-unknown-linux-gnu
store=${STORE:-results/paper.sqlite}
sample=${SAMPLE:-}
episodes=${EPISODES:-5}

rustup target list --installed | grep -qx "$target" || rustup target add "$target"
need=()
command -v aarch64-linux-gnu-gcc >/dev/null || need+=(gcc-aarch64-linux-gnu libc6-dev-arm64-cross)
command -v qemu-aarch64 >/dev/null || need+=(qemu-user)
if ((${#need[@]})); then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi

export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CC_aarch64_unknown_linux_gnu=aarch64-linux-gnu-gcc
export AR_aarch64_unknown_linux_gnu=aarch64-linux-gnu-ar
# qemu-user runs each aarch64 binary cargo would run (tests and the farm binary alike).
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64 -L /usr/aarch64-linux-gnu"

started=$SECONDS
cargo build --release --target "$target" --bin farm
cargo test --release --target "$target" --test numerics --no-run
echo "aarch64_check: built in $((SECONDS - started)) s" >&2

# One path per run of the test binary: the every-path test re-executes itself, which
# needs binfmt_misc for a foreign binary, so each path is asked for by FARM_SIMD instead.
for simd in neon scalar; do
    t=$SECONDS
    FARM_SIMD=$simd cargo test --release --target "$target" --test numerics -- \
        --exact the_jobs_hash_to_the_checked_in_fingerprints
    echo "aarch64_check: fingerprints under FARM_SIMD=$simd identical ($((SECONDS - t)) s)" >&2
done

t=$SECONDS
farm="target/$target/release/farm"
FARM_SIMD=neon qemu-aarch64 -L /usr/aarch64-linux-gnu "$farm" verify --db "$store" \
    --episodes "$episodes" ${sample:+--sample "$sample"}
echo "aarch64_check: farm verify of $store under NEON passed ($((SECONDS - t)) s); all in $((SECONDS - started)) s" >&2
