#!/usr/bin/env python3
"""Writes crates/twr-formats/tests/data/pyuff_58.uff with pyuff (an independent UFF
writer): a dataset 15 (nodes, which twr skips), an FRF H(f) = 1 / (1 + j f / 10) on
0-10 Hz in 0.5 Hz lines (dataset 58, complex, even spacing) and a time response
x(t) = sin(2 pi 3 t) at 256 Hz for 0.25 s (dataset 58, real, even spacing).
`pyuff_58b.uff` holds the same datasets written by pyuff as binary 58b (little-endian
doubles; pyuff announces 8 bytes per point for the complex FRF, which has 16).
`be_single_58b.uff` is built here byte by byte from the 58b definition, as pyuff does
not write it: two time responses F1 = cos(2 pi 5 t) and F2 = -2 t in N at 128 Hz for
0.25 s, big-endian single precision, the closing -1 on a line of its own after the
data (as some commercial writers do); pyuff reads it back here to the formulas.
`pyuff_58b_uneven.uff` (pyuff, binary, uneven abscissae, real and complex) and
`le_complex_single_58b.uff` (built here: a complex single-precision FRF, little-endian,
read back by pyuff) cover the other layouts.
`tests/uff.rs` compares what twr reads with these formulas.

Usage: pip install pyuff==2.5.8 numpy; python3 scripts/make_uff_fixture.py"""
import os
import struct

import numpy as np
import pyuff

data_dir = os.path.join(os.path.dirname(__file__), "..", "crates", "twr-formats", "tests", "data")


def write_pyuff(out, binary):
    if os.path.exists(out):
        os.remove(out)
    uff = pyuff.UFF(out)
    write_sets(uff, binary)
    print("wrote", out)


def write_sets(uff, binary):
    uff.write_sets(
        {"type": 15, "node_nums": [1, 2], "def_cs": [0, 0], "disp_cs": [0, 0], "color": [1, 1],
         "x": [0.0, 1.0], "y": [0.0, 0.0], "z": [0.0, 0.0]},
        mode="add",
    )
    f = np.arange(0, 10.5, 0.5)
    uff.write_sets(
        {"type": 58, "func_type": 4, "rsp_node": 2, "rsp_dir": 3, "ref_node": 1, "ref_dir": 3,
         "rsp_ent_name": "Z", "ref_ent_name": "a1", "id1": "H Z/a1 from pyuff",
         "x": f, "data": 1.0 / (1.0 + 1j * f / 10.0), "abscissa_spacing": 1,
         "abscissa_spec_data_type": 18, "abscissa_axis_units_lab": "Hz",
         "ordinate_axis_units_lab": "m", "orddenom_axis_units_lab": "m", "binary": binary,
         "orddenom_spec_data_type": 8},
        mode="add",
    )
    t = np.arange(64) / 256.0
    uff.write_sets(
        {"type": 58, "func_type": 1, "rsp_node": 2, "rsp_dir": 3, "ref_node": 0, "ref_dir": 0,
         "id1": "x from pyuff", "x": t, "data": np.sin(2 * np.pi * 3 * t), "abscissa_spacing": 1,
         "abscissa_spec_data_type": 17, "abscissa_axis_units_lab": "s",
         "ordinate_axis_units_lab": "m", "orddenom_spec_data_type": 0, "binary": binary},
        mode="add",
    )


def record(id1, rsp_ent, node, n, inc, ordinate_units):
    """ID lines and records 6-11 of a real, evenly spaced, single-precision time
    response (type 1) by the dataset's FORTRAN formats."""
    lines = [f"{id1:<80}", f"{'NONE':<80}", f"{'NONE':<80}", f"{'NONE':<80}", f"{'NONE':<80}"]
    lines.append("%5i%10i%5i%10i %10s%10i%4i %10s%10i%4i" % (1, 0, 0, 0, rsp_ent, node, 3, "NONE", 0, 0))
    lines.append("%10i%10i%10i%13.5e%13.5e%13.5e" % (2, n, 1, 0.0, inc, 0.0))
    for dtype, label, units in [(17, "Time", "s"), (13, "Force", ordinate_units), (0, "NONE", "NONE"), (0, "NONE", "NONE")]:
        lines.append("%10i%5i%5i%5i %-20s %-20s" % (dtype, 0, 0, 0, label, units))
    return "".join(l + "\n" for l in lines).encode("ascii")


def write_be_single(out):
    n, fs = 32, 128.0
    t = np.arange(n) / fs
    channels = [("F1 big-endian", "F1", 1, np.cos(2 * np.pi * 5 * t)), ("F2 big-endian", "F2", 2, -2 * t)]
    with open(out, "wb") as fh:
        for id1, ent, node, x in channels:
            data = struct.pack(">%df" % n, *x)
            fh.write(b"    -1\n")
            fh.write(b"%6ib%6i%6i%12i%12i%6i%6i%12i%12i\n" % (58, 2, 2, 11, len(data), 0, 0, 0, 0))
            fh.write(record(id1, ent, node, n, 1.0 / fs, "N"))
            fh.write(data)
            fh.write(b"\n    -1\n")
    # pyuff, an independent reader, reads it back to the formulas (single precision).
    sets = pyuff.UFF(out).read_sets()
    for s, (_, _, _, x) in zip(sets, channels):
        assert s["binary"] == 1 and s["byte_ordering"] == 2, s
        assert np.allclose(s["data"], x, rtol=0, atol=1e-6), (s["data"], x)
        assert abs(s["abscissa_inc"] - 1 / fs) < 1e-9
    print("wrote", out, "(read back by pyuff)")


def write_uneven(out):
    """pyuff's binary 58b of uneven abscissae: x^2 at x = 0, 0.1, 0.3, 0.7, 1.5 (real)
    and H(f) = 1 / (1 + j f / 10) at f = 1, 2, 4, 8 Hz (complex). pyuff announces 8
    bytes per point, where 16 and 24 are written."""
    if os.path.exists(out):
        os.remove(out)
    uff = pyuff.UFF(out)
    x = np.array([0.0, 0.1, 0.3, 0.7, 1.5])
    f = np.array([1.0, 2.0, 4.0, 8.0])
    for dset in (
        {"func_type": 1, "id1": "x squared", "x": x, "data": x ** 2},
        {"func_type": 4, "id1": "H uneven", "x": f, "data": 1.0 / (1.0 + 1j * f / 10.0)},
    ):
        dset.update({"type": 58, "binary": 1, "rsp_node": 1, "rsp_dir": 3, "ref_node": 0,
                     "ref_dir": 0, "abscissa_spacing": 0, "orddenom_spec_data_type": 0})
        uff.write_sets(dset, mode="add")
    print("wrote", out)


def write_le_complex_single(out):
    """A complex single-precision FRF, little-endian, built from the definition:
    H(f) = 1 / (1 + j f / 10) on 0-10 Hz in 0.5 Hz lines; pyuff reads it back."""
    f = np.arange(0, 10.5, 0.5)
    h = 1.0 / (1.0 + 1j * f / 10.0)
    data = struct.pack("<%df" % (2 * len(f)), *np.column_stack([h.real, h.imag]).ravel())
    lines = [f"{'H single':<80}"] + [f"{'NONE':<80}"] * 4
    lines.append("%5i%10i%5i%10i %10s%10i%4i %10s%10i%4i" % (4, 0, 0, 0, "Z", 2, 3, "a1", 1, 3))
    lines.append("%10i%10i%10i%13.5e%13.5e%13.5e" % (5, len(f), 1, 0.0, 0.5, 0.0))
    for dtype, units in [(18, "Hz"), (0, "m"), (8, "m"), (0, "NONE")]:
        lines.append("%10i%5i%5i%5i %-20s %-20s" % (dtype, 0, 0, 0, "NONE", units))
    with open(out, "wb") as fh:
        fh.write(b"    -1\n")
        fh.write(b"%6ib%6i%6i%12i%12i%6i%6i%12i%12i\n" % (58, 1, 2, 11, len(data), 0, 0, 0, 0))
        fh.write("".join(l + "\n" for l in lines).encode("ascii"))
        fh.write(data)
        fh.write(b"    -1\n")
    s = pyuff.UFF(out).read_sets()
    assert s["binary"] == 1 and s["ord_data_type"] == 5
    assert np.allclose(s["data"], h, rtol=0, atol=1e-7), s["data"]
    print("wrote", out, "(read back by pyuff)")


write_pyuff(os.path.join(data_dir, "pyuff_58.uff"), 0)
write_pyuff(os.path.join(data_dir, "pyuff_58b.uff"), 1)
write_be_single(os.path.join(data_dir, "be_single_58b.uff"))
write_uneven(os.path.join(data_dir, "pyuff_58b_uneven.uff"))
write_le_complex_single(os.path.join(data_dir, "le_complex_single_58b.uff"))
