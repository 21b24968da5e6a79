"""The engine step by step from Python: the virtual rig as a Python callable reaches
exactly the errors `twr run` writes for the same configuration, and bad input raises
the package's errors."""

import json
import subprocess

import numpy as np
import pytest

import twr

CONFIG = """\
strategy = "two-stage"
seed = 3
[rig]
preset = "F"
noise = true
[target]
builtin = "sine"
[si]
averages = 16
[iteration.two_stage]
z_updates = 3
p_updates = 2
max_first = 2
"""


def test_engine_loop_equals_twr_run(tmp_path, twr_bin):
    cfg = tmp_path / "run.toml"
    cfg.write_text(CONFIG)
    p = subprocess.run(
        [twr_bin, "-q", "run", str(cfg), "--out", str(tmp_path / "s")],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr
    cli = json.loads((tmp_path / "s/summary.json").read_text())["history"]

    rig = twr.VirtualRig.preset("F", seed=3, noise=True)
    eng = twr.Engine.from_config(CONFIG)
    plays = []
    while not eng.done:
        plays.append(eng.play)
        rig.plays = eng.play
        eng.submit(rig.play(eng.next_drive()))
    got = eng.history
    assert plays[0] == 0 and plays[1] == 101
    assert len(got) == len(cli) == 5
    for g, c in zip(got, cli):
        assert g["number"] == c["number"]
        assert g["errors"] == c["errors"]  # bit for bit: the same rig, the same noise
    assert eng.stop == {"reason": "complete"}

    # twr.run with the rig as a callable gives the same history
    again = twr.run(cfg, twr.VirtualRig.preset("F", seed=3, noise=True))
    assert [h["errors"] for h in again.history] == [h["errors"] for h in got]


def test_engine_refuses_bad_input():
    with pytest.raises(twr.TwrValueError, match="c2"):
        twr.Engine.from_config(CONFIG + "[iteration]\nc2 = -1.0\n")
    with pytest.raises(twr.TwrValueError, match="response"):
        twr.Engine.from_config(CONFIG).submit(np.zeros((2, 10)))
    with pytest.raises(twr.TwrFileNotFoundError):
        twr.run("/nonexistent/run.toml", lambda d: d)
