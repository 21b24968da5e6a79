#!/usr/bin/env python3
"""Writes crates/twr-formats/tests/data/pyuff_58.uff with pyuff (an independent UFF
writer): a dataset 15 (nodes, which twr skips), an FRF H(f) = 1 / (1 + j f / 10) on
0-10 Hz in 0.5 Hz lines (dataset 58, complex, even spacing) and a time response
x(t) = sin(2 pi 3 t) at 256 Hz for 0.25 s (dataset 58, real, even spacing).
`tests/uff.rs` compares what twr reads with these formulas.

Usage: pip install pyuff==2.5.8 numpy; python3 scripts/make_uff_fixture.py"""
import os

import numpy as np
import pyuff

out = os.path.join(os.path.dirname(__file__), "..", "crates", "twr-formats", "tests", "data", "pyuff_58.uff")
if os.path.exists(out):
    os.remove(out)
uff = pyuff.UFF(out)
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
     "ordinate_axis_units_lab": "m", "orddenom_axis_units_lab": "m",
     "orddenom_spec_data_type": 8},
    mode="add",
)
t = np.arange(64) / 256.0
uff.write_sets(
    {"type": 58, "func_type": 1, "rsp_node": 2, "rsp_dir": 3, "ref_node": 0, "ref_dir": 0,
     "id1": "x from pyuff", "x": t, "data": np.sin(2 * np.pi * 3 * t), "abscissa_spacing": 1,
     "abscissa_spec_data_type": 17, "abscissa_axis_units_lab": "s",
     "ordinate_axis_units_lab": "m", "orddenom_spec_data_type": 0},
    mode="add",
)
print("wrote", out)
