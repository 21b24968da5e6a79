"""Shared paths and helpers of the twr Python tests."""

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
NCODE = ROOT / "crates/twr-formats/tests/data/ncode_5ch.rsp"


def twr_binary():
    """The `twr` command-line binary to compare with: $TWR_BIN, else a build in the
    repository's target directory, else one on PATH; None if there is none."""
    env = os.environ.get("TWR_BIN")
    if env:
        return env
    for sub in ("release", "debug"):
        p = ROOT / "target" / sub / "twr"
        if p.exists():
            return str(p)
    return shutil.which("twr")


@pytest.fixture
def twr_bin():
    b = twr_binary()
    if b is None:
        pytest.skip("no twr binary (set TWR_BIN or cargo build -p twr-cli)")
    return b
