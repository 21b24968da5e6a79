"""The virtual rig from Python against `twr simulate` on the same drive (bit for bit)."""

import subprocess

import numpy as np
import pytest

import twr


def drive(n=2048, fs=1024.0):
    t = np.arange(n) / fs
    a = 1e-3 * np.sin(2 * np.pi * 5.0 * t)
    return twr.Signals(np.vstack([a, 0.5 * a]), fs, ["a1", "a2"], ["m", "m"])


def test_play_shapes_and_a_tracking_table():
    rig = twr.VirtualRig.preset("F")
    assert rig.drive_channels == ["a1", "a2"]
    d = drive()
    r = rig.play(d)
    assert r.fs == d.fs and r.n_samples == d.n_samples
    assert r.names == rig.observed_channels and rig.plays == 1
    # The position loop tracks a 5 Hz, 1 mm reference with nearly its amplitude (it
    # lags in phase): rms ratio of the second second within 5 % of 1.
    ratio = np.sqrt(np.mean(r["a1"][1024:] ** 2) / np.mean(d["a1"][1024:] ** 2))
    assert abs(ratio - 1.0) < 0.05, ratio
    # Noise off: plays are repeatable; a callable like a Python rig.
    assert rig(d) == r
    # A play number whose noise streams would wrap onto another play's is refused.
    rig.plays = 2**60
    with pytest.raises(ValueError, match=r"^plays: must be at most MAX_PLAY = 2\*\*60, got"):
        rig.plays = 2**60 + 1
    assert rig.plays == 2**60


def test_rig_from_file(tmp_path):
    p = tmp_path / "rig.toml"
    p.write_text('preset = "C"\npayload_kg = 100.0\n')
    rig = twr.VirtualRig.from_file(p)
    assert rig.play(drive()).n_channels == len(rig.observed_channels)
    p.write_text('preset = "C"\npayload_kgs = 100.0\n')
    with pytest.raises(ValueError, match="payload_kgs"):
        twr.VirtualRig.from_file(p)


@pytest.mark.parametrize("noise", [False, True])
def test_play_equals_twr_simulate(tmp_path, twr_bin, noise):
    d = drive()
    dp, rp = tmp_path / "d.csv", tmp_path / "r.csv"
    twr.write(dp, d)
    cmd = [twr_bin, "simulate", "--rig", "F", "--drive", str(dp), "--out", str(rp), "--seed", "7"]
    if noise:
        cmd.append("--noise")
    subprocess.run(cmd, check=True, capture_output=True)
    want = twr.read(rp)
    got = twr.VirtualRig.preset("F", seed=7, noise=noise).play(twr.read(dp))
    assert got.names == want.names
    np.testing.assert_array_equal(got.data, want.data)
