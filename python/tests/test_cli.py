"""The package against the `twr` command on the same files: rainflow, metrics with
damage and FRF give the same numbers (the same Rust code runs behind both)."""

import json
import subprocess

import numpy as np

import twr
from conftest import NCODE


def run(twr_bin, *args):
    p = subprocess.run([twr_bin, *map(str, args)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return p


def test_rainflow_equals_twr_rainflow(tmp_path, twr_bin):
    out = tmp_path / "rf.json"
    run(twr_bin, "rainflow", NCODE, "--json", out)
    cli = json.loads(out.read_text())["channels"]
    s = twr.read(NCODE)
    for ch in cli:
        got = list(twr.rainflow(s[ch["channel"]]))
        want = [(c["range"], c["mean"], c["count"], c["start"], c["end"]) for c in ch["cycles"]]
        assert got == want
        for d in ch["damage"]:
            assert twr.damage(s[ch["channel"]], d["slope"]) == d["damage"]


def test_metrics_with_damage_equal_twr_metrics(tmp_path, twr_bin):
    rng = np.random.default_rng(5)
    x = rng.standard_normal((2, 8192))
    t = twr.Signals(x, 256.0, ["Z", "P"], ["m", "rad"])
    r = twr.Signals(x * [[1.05], [0.9]] + 0.01 * rng.standard_normal(x.shape), 256.0, ["Z", "P"], ["m", "rad"])
    tp, rp, out = tmp_path / "t.csv", tmp_path / "r.csv", tmp_path / "m.json"
    twr.write(tp, t)
    twr.write(rp, r)
    run(twr_bin, "metrics", "--target", tp, "--response", rp, "--block", 512, "--band", "1:100",
        "--normalise", "P=Z", "--damage", "--slope", 3, "--slope", 6, "--json", out)
    cli = json.loads(out.read_text())["channels"]
    # Read back from the files, as the CLI did: CSV text round-trips exactly.
    py = twr.metrics(twr.read(tp), twr.read(rp), band=(1, 100), normalise={"P": "Z"},
                     block=512, slopes=[3, 6])
    assert py == cli


def test_frf_equals_twr_frf(tmp_path, twr_bin):
    rng = np.random.default_rng(6)
    u = rng.standard_normal((2, 8192))
    y = np.vstack([u[0] + 0.5 * np.roll(u[1], 1), u[1] - 0.2 * u[0]])
    dp, rp, out = tmp_path / "d.csv", tmp_path / "r.csv", tmp_path / "frf.json"
    twr.write(dp, twr.Signals(u, 512.0, ["u1", "u2"]))
    twr.write(rp, twr.Signals(y, 512.0, ["y1", "y2"]))
    run(twr_bin, "frf", "--drive", dp, "--response", rp, "--block", 512, "--out", out)
    cli = json.loads(out.read_text())
    r = twr.frf(twr.read(dp), twr.read(rp), block=512)
    np.testing.assert_array_equal(r.freq, np.array(cli["freq_hz"]))
    h = np.array(cli["h_re"]) + 1j * np.array(cli["h_im"])  # [output][input][line]
    np.testing.assert_array_equal(r.H, h.transpose(2, 0, 1))
    np.testing.assert_array_equal(r.coherence, np.array(cli["coherence"]).T)
    assert (cli["inputs"], cli["outputs"], cli["averages"]) == (r.inputs, r.outputs, r.averages)
