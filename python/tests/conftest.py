"""Shared paths and helpers of the twr Python tests."""

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
NCODE = ROOT / "crates/twr-formats/tests/data/ncode_5ch.rsp"


def twr_binary():
    """The `twr` command-line binary to compare with: $TWR_BIN, else the newest build
    in the repository's target directory (a stale release build must not win over a
    fresh debug one), else one on PATH; None if there is none."""
    env = os.environ.get("TWR_BIN")
    if env:
        return env
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    builds = [p for p in (target / "release/twr", target / "debug/twr") if p.exists()]
    if builds:
        return str(max(builds, key=lambda p: p.stat().st_mtime))
    return shutil.which("twr")


@pytest.fixture
def twr_bin():
    b = twr_binary()
    if b is None:
        pytest.skip("no twr binary (set TWR_BIN or cargo build -p twr-cli)")
    return b
