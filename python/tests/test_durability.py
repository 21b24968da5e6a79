"""twr.rainflow and twr.damage against the `rainflow` package (rainflow.extract_cycles),
cycle for cycle, on random, sine-plus-noise, integer plateaus and the real nCode RPC III
file; damage equals the sum over rainflow's cycles to 1e-12 relative."""

import numpy as np
import pytest
import rainflow

import twr
from conftest import NCODE

SLOPES = [3.0, 5.0, 8.0]


def cases():
    rng = np.random.default_rng(7)
    t = np.arange(5000) / 250.0
    yield "random", rng.standard_normal(5000)
    yield "sine_noise", 2.0 * np.sin(2 * np.pi * 3.0 * t) + 0.3 * rng.standard_normal(5000)
    yield "plateaus", rng.integers(0, 5, 800).astype(float)
    s = twr.read(NCODE)
    for name in s.names:
        yield "ncode:" + name, np.array(s[name])


@pytest.mark.parametrize("name,x", list(cases()), ids=[c[0] for c in cases()])
def test_cycles_and_damage_equal_rainflow_package(name, x):
    want = list(rainflow.extract_cycles(x))
    got = twr.rainflow(x)
    assert len(got) == len(want)
    # Same cycles, same order, bit for bit (range, mean are one subtraction or
    # addition of the same two doubles on both sides).
    assert list(got) == [(float(r), float(m), float(n), int(i), int(j)) for r, m, n, i, j in want]
    for m in SLOPES:
        ref = sum(n * r**m for r, _, n, _, _ in want)
        d = twr.damage(x, m)
        assert isinstance(d, float)
        assert abs(d - ref) <= 1e-12 * ref, (m, d, ref)
    ds = twr.damage(x, SLOPES)
    assert ds.shape == (3,)
    assert np.allclose(ds, got.damage(SLOPES), rtol=1e-12, atol=0)


def test_astm_e1049_example_counts():
    c = twr.rainflow([-2, 1, -3, 5, -1, 3, -4, 4, -2])
    by_range = {}
    for r, _, n, _, _ in c:
        by_range[r] = by_range.get(r, 0) + n
    assert by_range == {3: 0.5, 4: 1.5, 6: 0.5, 8: 1.0, 9: 0.5}
    assert c.count.dtype == np.float64 and c.start.dtype == np.int64


def test_damage_ratio_and_metrics_damage():
    rng = np.random.default_rng(3)
    x = rng.standard_normal((2, 4000))
    t = twr.Signals(x, 100.0, ["Z", "P"])
    r = twr.Signals(np.vstack([1.1 * x[0], x[1]]), 100.0, ["Z", "P"])
    d = twr.damage_ratio(t, r)
    assert [c["channel"] for c in d] == ["Z", "P"]
    for s in d[0]["slopes"]:
        assert s["damage_ratio"] == pytest.approx(1.1 ** s["slope"], rel=1e-12)
    assert all(s["damage_ratio"] == 1.0 for s in d[1]["slopes"])
    m = twr.metrics(t, r, damage=True, block=512)
    assert [s["slope"] for s in m[0]["damage"]] == SLOPES
    assert m[0]["relative_rms_error"] == pytest.approx(0.1, rel=1e-12)
    assert m[0]["damage"][2]["damage_ratio"] == pytest.approx(1.1**8, rel=1e-12)
    m4 = twr.metrics(t, r, slopes=[4])
    assert m4[0]["damage"][0]["damage_ratio"] == pytest.approx(1.1**4, rel=1e-12)
    assert "damage" not in twr.metrics(t, r, block=512)[0]


def test_level_crossings_on_bin_centres():
    levels, counts = twr.level_crossings([-1.0, 1.0, -1.0, 0.0, 0.25, -0.5], n=4)
    np.testing.assert_array_equal(levels, [-0.75, -0.25, 0.25, 0.75])
    np.testing.assert_array_equal(counts, [2, 2, 2, 1])
    # 10 periods of a sinusoid cross every level inside its range upwards 10 times.
    x = -np.cos(2 * np.pi * np.arange(1000) / 100.0)  # starts at its minimum
    lv, c = twr.level_crossings(x, levels=[-0.5, 0.0, 0.5])
    assert list(c) == [10, 10, 10]
    with pytest.raises(ValueError, match="levels"):
        twr.level_crossings(x, levels=[0.5, 0.0])
