"""`twr frf --out FILE.uff` read by pyuff, an independent UFF reader: the FRFs are
those of the JSON `twr frf` writes, on the same lines, and the ordinary coherences those
of the known systems."""

import json
import subprocess

import numpy as np
import pytest
import pyuff

import twr


def test_pyuff_reads_the_frf_and_coherence_twr_writes(tmp_path, twr_bin):
    rng = np.random.default_rng(4)
    fs, n = 512.0, 16 * 512
    x = rng.standard_normal((2, n))
    y = np.vstack([0.5 * x[0] + 0.25 * np.r_[0.0, x[0][:-1]] - x[1], 2.0 * x[1]])
    twr.write(tmp_path / "d.csv", twr.Signals(x, fs, ["a1", "a2"], ["m", "m"]))
    twr.write(tmp_path / "r.csv", twr.Signals(y, fs, ["Z", "P"], ["m", "rad"]))
    for out in ("h.json", "h.uff"):
        subprocess.run(
            [twr_bin, "-q", "frf", "--drive", tmp_path / "d.csv", "--response",
             tmp_path / "r.csv", "--block", "512", "--out", tmp_path / out],
            check=True,
        )
    j = json.loads((tmp_path / "h.json").read_text())
    sets = pyuff.UFF(str(tmp_path / "h.uff")).read_sets()
    assert len(sets) == 2 * 2 * 2
    freq = np.array(j["freq_hz"])
    for o, out_name in enumerate(j["outputs"]):
        for i, in_name in enumerate(j["inputs"]):
            h, c = sets[2 * (2 * o + i)], sets[2 * (2 * o + i) + 1]
            assert (h["func_type"], c["func_type"]) == (4, 6)
            assert (h["rsp_ent_name"], h["ref_ent_name"]) == (out_name, in_name)
            assert h["id1"].strip() == f"H {out_name}/{in_name}"
            assert h["ordinate_axis_units_lab"].strip() == ["m", "rad"][o]
            np.testing.assert_allclose(h["x"], freq, rtol=0, atol=1e-9)
            want = np.array(j["h_re"][o][i]) + 1j * np.array(j["h_im"][o][i])
            np.testing.assert_allclose(h["data"], want, rtol=1e-11, atol=1e-13)
            assert np.all((c["data"] >= 0) & (c["data"] <= 1 + 1e-12))
    # P is 2 a2 alone: its coherence with a2 is 1, with a1 0 up to the estimate's bias
    # (about 1 / averages: 31 blocks here).
    assert np.all(sets[7]["data"][1:] > 1 - 1e-9)
    assert np.mean(sets[5]["data"][1:]) < 0.08
    # The known systems: H_Z,a2 = -1, H_P,a2 = 2 (within the estimate's scatter).
    assert abs(np.mean(sets[2]["data"][5:-5]) + 1.0) < 0.05
    assert abs(np.mean(sets[6]["data"][5:-5]) - 2.0) < 1e-9


def test_pyuff_reads_the_time_responses_twr_writes_and_twr_reads_pyuffs(tmp_path):
    rng = np.random.default_rng(7)
    fs = 1000.0
    x = rng.standard_normal((2, 500)) * 1e-3
    twr.write(tmp_path / "rec.uff", twr.Signals(x, fs, ["front", "rear_lvdt"], ["m", "m"]))
    sets = pyuff.UFF(str(tmp_path / "rec.uff")).read_sets()
    assert [s["func_type"] for s in sets] == [1, 1]
    assert [s["id1"].strip() for s in sets] == ["front", "rear_lvdt"]
    for s, want in zip(sets, x):
        np.testing.assert_allclose(s["data"], want, rtol=1e-11, atol=0)
        np.testing.assert_allclose(s["x"], np.arange(500) / fs, rtol=0, atol=1e-12)
    # A record pyuff writes, read by twr (named by ID line 1, rate from the increment).
    out = tmp_path / "py.uff"
    u = pyuff.UFF(str(out))
    for name, v in (("left", x[0]), ("right", x[1])):
        u.write_sets(
            {"type": 58, "func_type": 1, "rsp_node": 1, "rsp_dir": 3, "ref_node": 0,
             "ref_dir": 0, "id1": name, "x": np.arange(500) / fs, "data": v,
             "abscissa_spacing": 1, "abscissa_spec_data_type": 17,
             "ordinate_axis_units_lab": "mm", "orddenom_spec_data_type": 0},
            mode="add",
        )
    r = twr.read(out)
    assert r.names == ["left", "right"] and r.fs == 1000.0
    np.testing.assert_allclose(r.data, x * 1e-3, rtol=1e-11)


def test_binary_58b_both_ways_with_pyuff(tmp_path, twr_bin):
    """Binary dataset 58b: pyuff reads what `twr convert --binary` and
    `twr frf --binary` write, bit for bit; twr reads pyuff's binary records."""
    rng = np.random.default_rng(11)
    fs = 1000.0
    x = rng.standard_normal((2, 600)) * 1e-3
    twr.write(tmp_path / "rec.csv", twr.Signals(x, fs, ["front", "rear"], ["m", "m"]))
    subprocess.run(
        [twr_bin, "-q", "convert", tmp_path / "rec.csv", tmp_path / "rec.uff", "--binary"],
        check=True,
    )
    sets = pyuff.UFF(str(tmp_path / "rec.uff")).read_sets()
    assert [(s["binary"], s["byte_ordering"], s["fp_format"]) for s in sets] == [(1, 1, 2)] * 2
    assert [s["id1"].strip() for s in sets] == ["front", "rear"]
    written = twr.read(tmp_path / "rec.csv").data
    for s, want in zip(sets, written):
        np.testing.assert_array_equal(s["data"], want)
    # The FRF file as 58b: the JSON's values, bit for bit.
    y = np.vstack([0.5 * x[0] - x[1], 2.0 * x[1]])
    twr.write(tmp_path / "r.csv", twr.Signals(y, fs, ["Z", "P"], ["m", "rad"]))
    for out, extra in (("h.json", []), ("h.uff", ["--binary"])):
        subprocess.run(
            [twr_bin, "-q", "frf", "--drive", tmp_path / "rec.csv", "--response",
             tmp_path / "r.csv", "--block", "200", "--out", tmp_path / out, *extra],
            check=True,
        )
    j = json.loads((tmp_path / "h.json").read_text())
    frfs = pyuff.UFF(str(tmp_path / "h.uff")).read_sets()
    assert len(frfs) == 8 and all(s["binary"] == 1 for s in frfs)
    h = frfs[2 * (2 * 1 + 1)]  # P / rear
    assert h["func_type"] == 4
    np.testing.assert_array_equal(h["data"].real, j["h_re"][1][1])
    np.testing.assert_array_equal(h["data"].imag, j["h_im"][1][1])
    # pyuff's binary time responses, read by twr (pyuff writes little-endian doubles).
    out = tmp_path / "py_b.uff"
    u = pyuff.UFF(str(out))
    for name, v in (("left", x[0]), ("right", x[1])):
        u.write_sets(
            {"type": 58, "binary": 1, "func_type": 1, "rsp_node": 1, "rsp_dir": 3,
             "ref_node": 0, "ref_dir": 0, "id1": name, "x": np.arange(600) / fs,
             "data": v, "abscissa_spacing": 1, "abscissa_spec_data_type": 17,
             "ordinate_axis_units_lab": "mm", "orddenom_spec_data_type": 0},
            mode="add",
        )
    r = twr.read(out)
    assert r.names == ["left", "right"] and r.fs == 1000.0
    np.testing.assert_allclose(r.data, x * 1e-3, rtol=1e-15)
    # twr.write(binary=True): pyuff reads it bit for bit; for a CSV it is refused.
    s = twr.Signals(x, fs, ["front", "rear"], ["m", "m"])
    twr.write(tmp_path / "w.unv", s, binary=True)
    back = pyuff.UFF(str(tmp_path / "w.unv")).read_sets()
    assert all(b["binary"] == 1 for b in back)
    np.testing.assert_array_equal(np.vstack([b["data"] for b in back]), x)
    np.testing.assert_array_equal(twr.read(tmp_path / "w.unv").data, x)
    with pytest.raises(twr.TwrValueError, match="binary is for a universal file"):
        twr.write(tmp_path / "w.csv", s, binary=True)
    assert not (tmp_path / "w.csv").exists()
