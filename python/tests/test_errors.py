"""Errors: ValueError subclasses naming the argument for bad input, OSError subclasses
for files, all under twr.TwrError; nothing crashes the interpreter."""

import numpy as np
import pytest

import twr


@pytest.fixture
def x():
    return np.random.default_rng(0).standard_normal((2, 4096))


def test_class_hierarchy():
    assert issubclass(twr.TwrValueError, twr.TwrError)
    assert issubclass(twr.TwrValueError, ValueError)
    assert issubclass(twr.TwrFileError, OSError)
    assert issubclass(twr.TwrFileNotFoundError, FileNotFoundError)
    assert issubclass(twr.RigError, twr.TwrError)
    assert issubclass(twr.TwrInternalError, twr.TwrError)


def test_wrong_rank_names_the_argument(x):
    with pytest.raises(twr.TwrValueError, match=r"^x: must be a 1-D or 2-D array, got shape \(2, 2, 4\)"):
        twr.psd(np.zeros((2, 2, 4)), 10.0)
    with pytest.raises(ValueError, match=r"^x: must be a 1-D array"):
        twr.rainflow(x)
    with pytest.raises(ValueError, match=r"^data: must be a 1-D or 2-D array"):
        twr.Signals(5.0, 10.0)
    with pytest.raises(ValueError, match=r"^drive: must be"):
        twr.frf(np.zeros((1, 1, 1)), x, 10.0)


def test_nan_names_the_argument_and_index(x):
    y = x.copy()
    y[1, 17] = np.nan
    with pytest.raises(ValueError, match=r"^response: non-finite value nan at index \(1, 17\)"):
        twr.frf(x, y, 10.0, block=256)
    with pytest.raises(ValueError, match=r"^x: non-finite value inf at index 3"):
        twr.rainflow([0.0, 1.0, 2.0, np.inf])
    with pytest.raises(ValueError, match=r"^data: non-finite"):
        twr.Signals([[0.0, np.nan]], 1.0)


def test_mismatched_lengths_and_rates(x):
    with pytest.raises(ValueError, match=r"^response: has 100 samples but drive has 4096"):
        twr.frf(x, x[:, :100], 10.0)
    with pytest.raises(ValueError, match=r"^y: has 10 samples but x has 4096"):
        twr.csd(x, x[:, :10], 10.0)
    a = twr.Signals(x, 10.0, ["a", "b"])
    b = twr.Signals(x, 20.0, ["a", "b"])
    with pytest.raises(ValueError, match="sample rates"):
        twr.metrics(a, b)
    with pytest.raises(ValueError, match=r"^response: sampled at 20.0 Hz"):
        twr.frf(a, b)
    # An input that is never excited, refused by the core as `twr frf` refuses it,
    # named as the Frf would name it.
    dead = np.vstack([x[0], np.zeros_like(x[0])])
    with pytest.raises(ValueError, match=r"^drive: input 'u1' is never excited"):
        twr.frf(dead, x, 10.0, block=16)
    named = twr.Signals(dead, 10.0, ["a1", "a2"])
    with pytest.raises(ValueError, match=r"^drive: input 'a2' is never excited"):
        twr.frf(named, x, block=16)


def test_unknown_window_estimator_and_bad_welch(x):
    with pytest.raises(ValueError, match=r"^window: unknown window 'hanx'"):
        twr.psd(x, 10.0, window="hanx")
    with pytest.raises(ValueError, match=r"^estimator: unknown FRF estimator 'H3'"):
        twr.frf(x, x, 10.0, estimator="H3")
    with pytest.raises(ValueError, match=r"^overlap: must be a fraction in \[0, 1\), got 1.0"):
        twr.psd(x, 10.0, overlap=1.0)
    with pytest.raises(ValueError, match=r"^block: must be an integer"):
        twr.psd(x, 10.0, block=256.0)
    with pytest.raises(ValueError, match="shorter than one block"):
        twr.psd(x[:, :100], 10.0, block=256)
    with pytest.raises(ValueError, match=r"^fs: must be finite and positive, got -1"):
        twr.psd(x, -1)
    # A rate no time history has, as the CLI's readers refuse it.
    with pytest.raises(ValueError, match=r"^fs: a sample rate of 1e-300 Hz is outside"):
        twr.Signals(x, 1e-300, ["a", "b"], ["m", "m"])
    with pytest.raises(ValueError, match=r"^fs: a sample rate of 1e\+09 Hz is outside"):
        twr.psd(x, 1e9)
    with pytest.raises(ValueError, match=r"^fs: the sample rate is needed"):
        twr.psd(x)
    with pytest.raises(ValueError, match=r"^slope: must be finite and positive"):
        twr.damage(x[0], -3)
    with pytest.raises(ValueError, match=r"^slope: must be at most 30"):
        twr.damage(x[0], 1e6)
    # The limits are the Rust core's own (exported by the extension, not repeated).
    assert twr.MAX_SLOPE == 30.0 and twr.MAX_PLAY == 2**60
    assert twr.PLAUSIBLE_FS == (1e-3, 1e7)
    with pytest.raises(ValueError, match=r"^x: must hold real numbers"):
        twr.rainflow(np.array([1j, 2j]))


def test_signals_refuses_bad_names():
    with pytest.raises(ValueError, match=r"^names: 1 names were given for 2 channels"):
        twr.Signals(np.zeros((2, 3)), 1.0, ["a"])
    with pytest.raises(ValueError, match=r"^names: channel name 'a' appears more than once"):
        twr.Signals(np.zeros((2, 3)), 1.0, ["a", "a"])
    with pytest.raises(ValueError, match=r"^names: the name of channel 1 is empty"):
        twr.Signals(np.zeros((2, 3)), 1.0, ["a", " "])


def test_file_errors_are_oserrors(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        twr.read(tmp_path / "nope.csv")
    bad = tmp_path / "bad.rsp"
    bad.write_bytes(b"FORMAT" + b"\0" * 100)
    with pytest.raises(twr.TwrFileError, match="bad.rsp") as e:
        twr.read(bad)
    assert isinstance(e.value, OSError)
    txt = tmp_path / "x.txt"
    txt.write_text("a\n1\n")
    with pytest.raises(OSError, match="unknown time-history extension"):
        twr.read(txt)
    s = twr.Signals(np.zeros((1, 4)), 1.0)
    with pytest.raises(OSError):
        twr.write(tmp_path / "no_such_dir" / "s.csv", s)
    assert not (tmp_path / "no_such_dir").exists()
    csv = tmp_path / "t.csv"
    csv.write_text("a,b\n1,2\n3,x\n")
    with pytest.raises(OSError, match="t.csv"):
        twr.read(csv, fs=10.0)


def test_rig_errors():
    with pytest.raises(ValueError, match="name"):
        twr.VirtualRig.preset("Q")
    rig = twr.VirtualRig.preset("B")
    wrong = twr.Signals(np.zeros((1, 100)), 1024.0, ["a3"])
    with pytest.raises(twr.RigError, match=r"drive channels \[a3\] do not match"):
        rig.play(wrong)
    with pytest.raises(FileNotFoundError):
        twr.VirtualRig.from_file("/no/such/rig.toml")
