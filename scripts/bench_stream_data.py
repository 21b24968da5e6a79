#!/usr/bin/env python3
"""Write the long-record benchmark files of issue 14: a drive and a response file in
RPC III FLOATING_POINT at 1024 Hz, of any duration and channel count, group by group
(memory does not grow with the duration).

The drive channels are seeded white noise; response o is a fixed linear system of the
drives plus 10 % noise, y_o[t] = sum_i g_oi (x_i[t - d_oi] - 0.5 x_i[t - d_oi - 1]),
g_oi = 1 / (1 + (o + 2 i) % 5), d_oi = (o + i) % 4 (the system of
scripts/bench_frf_scipy.py), so the FRF is known and the coherence high.

Usage: python3 scripts/bench_stream_data.py --seconds 3600 --drives 6 --responses 18 \\
           --out-dir /tmp/twr-bench-stream [--seed 14]
writes OUT_DIR/drive_<S>s_<N>.drv and OUT_DIR/response_<S>s_<M>.rsp.
"""

import argparse
import os
import struct

import numpy as np

FS = 1024
PPF, PPG = 1024, 2048


def header(n_channels, frames, names, units, time_type):
    recs = [
        ("FORMAT", "BINARY"),
        ("NUM_HEADER_BLOCKS", ""),
        ("NUM_PARAMS", ""),
        ("FILE_TYPE", "TIME_HISTORY"),
        ("DATA_TYPE", "FLOATING_POINT"),
        ("DELTA_T", f"{1.0 / FS:.15E}"),
        ("CHANNELS", str(n_channels)),
        ("PTS_PER_FRAME", str(PPF)),
        ("PTS_PER_GROUP", str(PPG)),
        ("FRAMES", str(frames)),
        ("TIME_TYPE", time_type),
    ]
    for c in range(n_channels):
        recs += [
            (f"DESC.CHAN_{c + 1}", names[c]),
            (f"UNITS.CHAN_{c + 1}", units[c]),
            (f"SCALE.CHAN_{c + 1}", "1.0E+00"),
        ]
    blocks = -(-len(recs) // 4)
    recs[1] = ("NUM_HEADER_BLOCKS", str(blocks))
    recs[2] = ("NUM_PARAMS", str(len(recs)))
    out = bytearray()
    for k, v in recs:
        out += k.encode("ascii").ljust(32, b"\0") + v.encode("ascii").ljust(96, b"\0")
    out += b"\0" * (blocks * 512 - len(out))
    return bytes(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=int, required=True)
    ap.add_argument("--drives", type=int, required=True)
    ap.add_argument("--responses", type=int, required=True)
    ap.add_argument("--out-dir", required=True)
    ap.add_argument("--seed", type=int, default=14)
    a = ap.parse_args()
    n = a.seconds * FS
    if n % PPG:
        raise SystemExit(f"--seconds must give a whole number of {PPG}-point groups")
    groups = n // PPG
    ni, no = a.drives, a.responses
    os.makedirs(a.out_dir, exist_ok=True)
    dpath = os.path.join(a.out_dir, f"drive_{a.seconds}s_{ni}.drv")
    rpath = os.path.join(a.out_dir, f"response_{a.seconds}s_{no}.rsp")
    # g and d as in bench_frf_scipy.py, as one matrix per delay.
    gd = np.zeros((4, no, ni))
    for o in range(no):
        for i in range(ni):
            gd[(o + i) % 4, o, i] = 1.0 / (1.0 + (o + 2 * i) % 5)
    rng = np.random.default_rng(a.seed)
    tail = np.zeros((ni, 5))  # the last samples of the previous group, for the delays
    with open(dpath, "wb") as fd, open(rpath, "wb") as fr:
        fd.write(header(ni, n // PPF, [f"drive{i + 1}" for i in range(ni)], ["mm"] * ni, "DRIVE"))
        fr.write(header(no, n // PPF, [f"resp{o + 1}" for o in range(no)], ["m/s^2"] * no, "RESPONSE"))
        for _ in range(groups):
            x = rng.standard_normal((ni, PPG))
            xe = np.concatenate([tail, x], axis=1)  # xe[:, 5 + t] = x[:, t]
            y = 0.1 * rng.standard_normal((no, PPG))
            for d in range(4):
                u = xe[:, 5 - d : 5 - d + PPG] - 0.5 * xe[:, 4 - d : 4 - d + PPG]
                y += gd[d] @ u
            tail = xe[:, -5:]
            fd.write(x.astype("<f4").tobytes())
            fr.write(y.astype("<f4").tobytes())
    print(dpath)
    print(rpath)


if __name__ == "__main__":
    main()
