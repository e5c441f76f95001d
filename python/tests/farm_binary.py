"""The farm binary the Python tests drive: FARM_BIN, or target/release/farm of this
repository."""

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


def farm_bin() -> str:
    path = os.environ.get("FARM_BIN") or str(REPO / "target" / "release" / "farm")
    if not os.path.exists(path):
        pytest.fail(f"no farm binary at {path}: run `cargo build --release` or set FARM_BIN")
    return path
