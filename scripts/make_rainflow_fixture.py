#!/usr/bin/env python3
"""Make the rainflow reference fixture: cycles of the Python package `rainflow`.

Writes crates/twr-core/tests/fixtures/rainflow_reference.json with, for each case,
the output of `rainflow.extract_cycles` (range, mean, count, start index, end index, in
the order it yields them) and the pseudo-damage sum(count * range**m) for m = 3, 5, 8
summed over those cycles in that order:

  * "random": 4000 seeded Gaussian samples, rounded to 6 decimals (so the decimal text
    in the fixture is the exact double both sides compute with, and some ranges tie
    exactly, which exercises the `X < Y` tie rule);
  * "sine_noise": a 3 Hz sine of amplitude 2 plus seeded noise (sd 0.3), 4000 samples
    at 200 Hz, rounded the same way;
  * "plateaus": random integers 0..5 (many repeated samples and equal ranges);
  * "ncode": every channel of the real nCode RPC III file
    crates/twr-formats/tests/data/ncode_5ch.rsp, as twr reads it: count * SCALE as
    doubles, millimetres converted to metres (x 1e-3), the other units (N, m/s^2)
    already SI. The samples are read here by a small reader of the format and checked
    against the independent `rpc3-file` package (which returns float32) to 1e-6.

Inputs of the synthetic cases are stored in the fixture; the nCode samples are not
(the Rust test reads the file itself).

crates/twr-core/tests/rainflow_reference.rs checks twr_core::durability against the
synthetic cases; crates/twr-cli/tests/rainflow_cli.rs checks `twr rainflow` against all.

Usage (in a throw-away virtual environment):
    python3 -m venv /tmp/rfvenv && /tmp/rfvenv/bin/pip install rainflow numpy rpc3-file
    /tmp/rfvenv/bin/python scripts/make_rainflow_fixture.py
"""

import json
import os
import struct

import numpy as np
import rainflow

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "crates/twr-core/tests/fixtures/rainflow_reference.json")
NCODE = os.path.join(ROOT, "crates/twr-formats/tests/data/ncode_5ch.rsp")
SEED = 20261216
SLOPES = [3.0, 5.0, 8.0]
# Unit conversions twr applies on reading (crates/twr-formats/src/units.rs), for the
# units the nCode file uses.
SI = {"mm": 1e-3}


def read_rpc3_short(path):
    """Channel names, units and values (count * scale, float64) of an RPC III file
    with SHORT_INTEGER data."""
    raw = open(path, "rb").read()

    def record(k):
        rec = raw[128 * k : 128 * (k + 1)]
        key = rec[:32].split(b"\0")[0].decode("latin-1").strip()
        val = rec[32:].split(b"\0")[0].decode("latin-1").strip()
        return key, val

    params = dict(record(k) for k in range(3))
    n_blocks = int(params["NUM_HEADER_BLOCKS"])
    n_params = int(params["NUM_PARAMS"])
    params.update(record(k) for k in range(n_params))
    # SHORT_INTEGER is the default when DATA_TYPE is absent (as in the nCode file).
    assert params.get("DATA_TYPE", "SHORT_INTEGER") == "SHORT_INTEGER"
    nch = int(params["CHANNELS"])
    ppf = int(params["PTS_PER_FRAME"])
    ppg = int(params["PTS_PER_GROUP"])
    frames = int(params["FRAMES"])
    total = ppf * frames
    n_groups = -(-total // ppg)
    data = np.frombuffer(raw, dtype="<i2", offset=512 * n_blocks)
    chans = [[] for _ in range(nch)]
    pos = 0
    for _ in range(n_groups):
        for c in range(nch):
            chans[c].append(data[pos : pos + ppg])
            pos += ppg
    out = []
    for c in range(nch):
        counts = np.concatenate(chans[c])[:total].astype(np.float64)
        scale = float(params[f"SCALE.CHAN_{c + 1}"])
        unit = params.get(f"UNITS.CHAN_{c + 1}", "")
        values = counts * scale
        if unit in SI:
            values = values * SI[unit]
        out.append((params[f"DESC.CHAN_{c + 1}"], unit, values))
    return out, float(params["DELTA_T"])


def check_against_rpc3_file(channels):
    try:
        import rpc3
    except ImportError:
        print("rpc3-file not installed: nCode samples not cross-checked")
        return
    theirs, _ = rpc3.read(NCODE)
    for (name, unit, ours), ch in zip(channels, theirs):
        ref = np.asarray(ch.data, dtype=np.float64) * SI.get(unit, 1.0)
        assert ch.name == name, (ch.name, name)
        err = np.max(np.abs(ours - ref)) / np.max(np.abs(ref))
        assert err < 1e-6, (name, err)


def cycles_of(x):
    cyc = list(rainflow.extract_cycles(x))
    damage = [sum(n * r**m for r, _, n, _, _ in cyc) for m in SLOPES]
    return {
        "cycles": [[float(r), float(mu), float(n), int(i), int(j)] for r, mu, n, i, j in cyc],
        "damage": damage,
    }


def main():
    rng = np.random.default_rng(SEED)
    random = np.round(rng.standard_normal(4000), 6)
    t = np.arange(4000) / 200.0
    sine_noise = np.round(2.0 * np.sin(2 * np.pi * 3.0 * t) + 0.3 * rng.standard_normal(4000), 6)
    plateaus = rng.integers(0, 5, 600).astype(np.float64)
    cases = []
    for name, x in [("random", random), ("sine_noise", sine_noise), ("plateaus", plateaus)]:
        cases.append({"name": name, "x": [float(v) for v in x], **cycles_of(x.tolist())})
    channels, dt = read_rpc3_short(NCODE)
    check_against_rpc3_file(channels)
    ncode = [
        {"channel": name, "unit": unit, "n": len(v), **cycles_of(v.tolist())}
        for name, unit, v in channels
    ]
    fx = {
        "generator": "scripts/make_rainflow_fixture.py",
        "rainflow_version": rainflow.__version__,
        "numpy_version": np.__version__,
        "seed": SEED,
        "slopes": SLOPES,
        "cycle_fields": ["range", "mean", "count", "start", "end"],
        "cases": cases,
        "ncode": {"file": "crates/twr-formats/tests/data/ncode_5ch.rsp", "delta_t": dt, "channels": ncode},
    }
    with open(OUT, "w") as f:
        json.dump(fx, f, separators=(",", ":"))
        f.write("\n")
    print(f"wrote {OUT}: {sum(len(c['cycles']) for c in cases)} synthetic cycles, "
          f"{sum(len(c['cycles']) for c in ncode)} nCode cycles")


if __name__ == "__main__":
    main()
