"""Offline sessions from Python (`twr.OfflineSession`): the same library and folder as
`twr session`, so Python and the command line give the same session and take turns."""

import json
import subprocess

import numpy as np
import pytest

import twr

CONFIG = """
strategy = "two-stage"
seed = 3
[rig]
preset = "F"
[target]
builtin = "sine"
[si]
averages = 12
[iteration.two_stage]
z_updates = 2
p_updates = 1
[files]
drive_format = "csv"
"""


def play(session, rig, out):
    """Plays the awaited drive file on the (noise-free) virtual rig into `out`."""
    drive = twr.read(session.folder / session.awaiting["file"])
    twr.write(out, rig.play(drive))
    return out


def test_a_python_session_equals_the_command_lines(tmp_path, twr_bin):
    cfg = tmp_path / "lab.toml"
    cfg.write_text(CONFIG)
    rig = twr.VirtualRig.preset("F")
    s = twr.OfflineSession.init(cfg, tmp_path / "py")
    assert s.awaiting["file"] == "si/drive.csv"
    assert s.awaiting["play"] == {"kind": "si", "pass": 0}
    k = 0
    while s.awaiting is not None:
        out = s.next(play(s, rig, tmp_path / f"py_{k}.csv"))
        if k == 0:
            assert [d["dof"] for d in out["si_scales"]] == ["Z", "P"]
            assert all(abs(d["gain"] - 1.0) < 0.1 for d in out["si_scales"])
        else:
            assert out["record"]["number"] == k
            judged = [c["correlation"] for c in out["correlations"] if c["judged"]]
            assert judged and min(judged) > 0.99, out["correlations"]
        k += 1
        assert k < 10
    assert k == 1 + 3
    # The same session through the command line, the rig played by `twr simulate`.
    cli = tmp_path / "cli"
    subprocess.run([twr_bin, "-q", "session", "init", cfg, cli], check=True)
    for j in range(k):
        pending = json.loads((cli / "offline.json").read_text())["awaiting"]["file"]
        r = tmp_path / f"cli_{j}.csv"
        subprocess.run(
            [twr_bin, "-q", "simulate", "--rig", "F", "--drive", cli / pending, "--out", r],
            check=True,
        )
        subprocess.run([twr_bin, "-q", "session", "next", cli, "--response", r], check=True)
    a = s.status()
    b = json.loads(
        subprocess.run(
            [twr_bin, "session", "status", cli, "--json"], check=True, capture_output=True
        ).stdout
    )
    assert a["phase"] == b["phase"] == "stopped"
    assert a["history"] == b["history"]
    assert (tmp_path / "py/update_003/drive.csv").read_bytes() == (
        cli / "update_003/drive.csv"
    ).read_bytes()


def test_refused_responses_change_nothing_and_undo_takes_a_step_back(tmp_path):
    cfg = tmp_path / "lab.toml"
    cfg.write_text(CONFIG)
    rig = twr.VirtualRig.preset("F")
    s = twr.OfflineSession.init(cfg, tmp_path / "s")
    si = play(s, rig, tmp_path / "si.csv")
    # A unit slip at the identification step: mm values under an [m] header.
    r = twr.read(si)
    slip = twr.Signals(r.data * 1000.0, r.fs, r.names, r.units)
    twr.write(tmp_path / "slip.csv", slip)
    before = (tmp_path / "s/offline.json").read_bytes()
    with pytest.raises(twr.TwrValueError, match="other units than its header says"):
        s.next(tmp_path / "slip.csv")
    assert (tmp_path / "s/offline.json").read_bytes() == before
    s.next(si)
    u1 = play(s, rig, tmp_path / "u1.csv")
    out = s.next(u1)
    assert out["record"]["number"] == 1
    back = s.undo()
    assert back["accepted"] == 1 and back["undone"]["play"] == {"kind": "update", "number": 1}
    assert s.awaiting["file"] == "update_001/drive.csv"
    assert s.status()["undoable"] == {"kind": "si", "pass": 0}
    # The same response again, no longer a duplicate; a second time it is one.
    assert s.next(u1)["record"]["number"] == 1
    with pytest.raises(twr.TwrValueError, match="duplicate"):
        s.next(u1)
    # Reopened from its folder, the session is the same.
    again = twr.OfflineSession(tmp_path / "s")
    assert again.status()["history"] == s.status()["history"]


def test_bad_arguments_and_folders_are_refused(tmp_path):
    with pytest.raises(twr.TwrValueError, match=r"^folder: must be a path"):
        twr.OfflineSession(3)
    with pytest.raises(twr.TwrFileError, match="not an offline session folder"):
        twr.OfflineSession(tmp_path)
    cfg = tmp_path / "lab.toml"
    cfg.write_text(CONFIG + "\n[si.typo]\n")
    with pytest.raises(twr.TwrValueError, match="lab.toml"):
        twr.OfflineSession.init(cfg, tmp_path / "s")
    assert not (tmp_path / "s").exists()
    cfg.write_text(CONFIG)
    s = twr.OfflineSession.init(cfg, tmp_path / "s")
    with pytest.raises(twr.TwrValueError, match=r"^ignore_time: must be True or False"):
        s.next(tmp_path / "x.csv", ignore_time=1)
    with pytest.raises(twr.TwrValueError, match="nothing to take back"):
        s.undo()
    with pytest.raises(twr.TwrValueError, match="already holds files"):
        twr.OfflineSession.init(cfg, tmp_path / "s")


def test_a_recording_longer_than_its_drive_is_cut_at_its_copy_of_the_command(tmp_path):
    cfg = tmp_path / "lab.toml"
    cfg.write_text(CONFIG + 'align = { channel = "CMD", drive = "a1" }\n')
    rig = twr.VirtualRig.preset("F")
    s = twr.OfflineSession.init(cfg, tmp_path / "s")
    drive = twr.read(s.folder / s.awaiting["file"])
    r = rig.play(drive)
    lead, tail = 777, 123
    rec = np.concatenate(
        [
            np.pad(r.data, ((0, 0), (lead, tail)), mode="edge"),
            np.pad(drive.data[:1] * 1e3, ((0, 0), (lead, tail)), mode="edge"),
        ]
    )
    long = tmp_path / "long.csv"
    twr.write(long, twr.Signals(rec, r.fs, r.names + ["CMD"], r.units + ["mm"]))
    out = s.next(long)
    assert out["aligned"]["offset"] == lead
    assert out["aligned"]["recorded_samples"] == lead + drive.data.shape[1] + tail
    assert out["aligned"]["correlation"] > 0.999999
    assert abs(out["aligned"]["fraction"]) < 1e-6 and out["timing_warning"] is None
    # Inverted wiring is refused by name and changes nothing.
    s2 = twr.OfflineSession.init(cfg, tmp_path / "s2")
    rec[-1] = -rec[-1]
    bad = tmp_path / "inverted.csv"
    twr.write(bad, twr.Signals(rec, r.fs, r.names + ["CMD"], r.units + ["mm"]))
    before = (tmp_path / "s2/offline.json").read_bytes()
    with pytest.raises(twr.TwrValueError, match="it holds the drive inverted"):
        s2.next(bad)
    assert (tmp_path / "s2/offline.json").read_bytes() == before
