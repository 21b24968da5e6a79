"""Signals, twr.read and twr.write: shapes, dtypes, conversion of float32, lists and
non-contiguous input, round trips through CSV and RPC III."""

import numpy as np
import pytest

import twr
from conftest import NCODE


def test_read_the_ncode_file_in_si():
    s = twr.read(NCODE)
    assert s.data.shape == (5, 2048) and s.data.dtype == np.float64
    assert s.data.flags.c_contiguous and not s.data.flags.writeable
    assert s.fs == 250.0
    assert s.units == ["N", "m/s^2", "N", "N", "m"]  # mm converted to m
    assert s.names[0] == "FDO_54xLoc_sh"
    # nCode's own statistics in the header: max 1001.4969 mm on channel 5; nCode stores
    # its peak one count low (see crates/twr-formats/tests/rpc3_read.rs), so within one
    # count of SCALE 3.056326e-2 mm.
    assert abs(s["D_23magLo"].max() - 1.0014969) <= 3.06e-5


@pytest.mark.parametrize("ext", ["csv", "rsp"])
def test_write_read_round_trip(tmp_path, ext):
    rng = np.random.default_rng(1)
    x = rng.standard_normal((3, 1024))
    s = twr.Signals(x, 512.0, ["a", "b", "c"], ["m", "N", "rad"])
    p = tmp_path / f"s.{ext}"
    twr.write(p, s)
    back = twr.read(p)
    assert back.names == s.names and back.units == s.units and back.fs == s.fs
    if ext == "csv":
        assert back == s  # shortest round-trip text: exact
    else:
        # 16-bit counts: error at most half a count of each channel's scale.
        step = np.abs(x).max(axis=1, keepdims=True) / 32752
        assert np.all(np.abs(back.data - x) <= 0.5 * step * (1 + 1e-9))


def test_input_conversion_float32_lists_and_non_contiguous():
    base = np.arange(40, dtype=np.float64).reshape(4, 10)
    view = base[::2, ::3]  # non-contiguous (2, 4)
    assert not view.flags.c_contiguous
    s = twr.Signals(view, 10.0)
    assert s.data.flags.c_contiguous and s.data.dtype == np.float64
    np.testing.assert_array_equal(s.data, view)
    assert s.names == ["ch0", "ch1"] and s.units == ["", ""]
    s32 = twr.Signals(base.astype(np.float32), 10.0)
    assert s32.data.dtype == np.float64 and np.array_equal(s32.data, base)
    assert twr.Signals([1, 2, 3], 1.0).data.shape == (1, 3)
    # The input is copied: changing it later does not change the Signals.
    a = np.zeros((1, 5))
    s = twr.Signals(a, 1.0)
    a[0, 0] = 1.0
    assert s.data[0, 0] == 0.0
    # Fortran order and float32, non-contiguous into the spectra and rainflow.
    rng = np.random.default_rng(2)
    x = np.asfortranarray(rng.standard_normal((2, 4096)))
    f1, p1 = twr.psd(x, 100.0, 256)
    f2, p2 = twr.psd(np.ascontiguousarray(x), 100.0, 256)
    np.testing.assert_array_equal(p1, p2)
    x32 = rng.standard_normal(3000).astype(np.float32)
    assert list(twr.rainflow(x32)) == list(twr.rainflow(x32.astype(np.float64)))
    y = rng.standard_normal(6000)
    assert list(twr.rainflow(y[::2])) == list(twr.rainflow(y[::2].copy()))


def test_signals_accessors():
    s = twr.Signals(np.ones((2, 100)), 50.0, ["z", "p"], ["m", "rad"])
    assert s.n_channels == 2 and s.n_samples == 100 and len(s) == 100
    assert s.duration == 2.0
    assert s["p"].shape == (100,)
    with pytest.raises(KeyError, match="no channel named 'q'"):
        s["q"]
    assert s.select(["p"]).names == ["p"]
    assert "2 channels x 100 samples" in repr(s)
