"""The Matsuoka CPG (eq. 6-8) with Table 3's constants: measured, sustained oscillation."""
import numpy as np
import pytest

from animata.config import CPGSection
from animata.control.cpg import CPG, inhibition_matrix, inhibitor_table

C = CPGSection()
DT = 1 / 60


def run_cpg(n=36, b=20.0, g=1.0, seconds=60.0, inhibitors=C.inhibitors, substeps=C.dt_substeps, tr=C.tr, ta=C.ta):
    cpg = CPG(1, n, C.a, tr, ta, inhibitors, DT, substeps, C.output_scale)
    cpg.reset(np.where(np.arange(n) % 2 == 0, 0.1, 0.0)[None])
    G, B = np.full((1, n), g), np.full((1, n), b)
    out, ys = [], []
    for _ in range(int(seconds / DT)):
        out.append(cpg.step(G, B)[0].copy())
        ys.append(cpg.y[0].copy())
    return np.array(out), np.array(ys)


def frequency(signal, dt=DT):
    s = signal - signal.mean()
    up = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    if len(up) < 3:
        return 0.0
    return (len(up) - 1) / ((up[-1] - up[0]) * dt)


@pytest.mark.slow
def test_table3_constants_sustain_an_oscillation_under_60_hz():
    out, y = run_cpg(b=20.0)
    late, mid = out[-600:, 0], out[-1800:-1200, 0]  # last 10 s vs 20-30 s
    amp_late, amp_mid = np.ptp(late), np.ptp(mid)
    f = frequency(out[-1800:, 0])
    assert amp_late > 0.5, f"torque signal should swing, got peak-to-peak {amp_late}"
    assert amp_late > 0.9 * amp_mid, "oscillation must sustain, not decay"
    assert 0.3 < f < 3.0 and f < 60.0, f"measured {f} Hz"
    # the torque signal tanh((y - z)/s) is near zero-mean over whole periods: both signs
    assert out[-1800:, 0].min() < -0.3 and out[-1800:, 0].max() > 0.3


def test_the_two_antagonist_groups_fire_in_antiphase():
    _, y = run_cpg(b=20.0)
    even, odd = y[-1200:, 0], y[-1200:, 1]
    assert np.corrcoef(even, odd)[0, 1] < -0.5


@pytest.mark.slow
def test_b_sets_the_frequency():
    fs = [frequency(run_cpg(b=b, seconds=40)[0][-1200:, 0]) for b in (12.0, 20.0, 40.0)]
    assert fs[0] < fs[1] < fs[2], fs
    assert 0.3 < fs[0] and fs[2] < 3.0


def test_printed_constants_do_not_oscillate_in_a_plain_pair():
    """The trap in the paper: with a_ij = 1.07 a half-centre pair settles (docs/paper.md)."""
    out, _ = run_cpg(n=2, inhibitors=2, b=20.0)
    assert np.ptp(out[-600:, 0]) < 1e-3


def test_antiphase_eigenvalue_meets_matsuoka_condition():
    A = inhibition_matrix(36, C.inhibitors, C.a)
    lam = np.linalg.eigvalsh(A).min()
    assert lam == pytest.approx(-C.inhibitors * C.a)
    assert 1 + C.tr / C.ta < -lam < 1 + C.b_min  # 1 + T_r/T_a < k a < 1 + b
    t = inhibitor_table(36, C.inhibitors)
    assert t.shape == (36, C.inhibitors) and np.all((t - np.arange(36)[:, None]) % 2 == 1)


@pytest.mark.slow
def test_euler_substeps_are_accurate():
    f4 = frequency(run_cpg(b=30.0, seconds=30)[0][-900:, 0])
    f40 = frequency(run_cpg(b=30.0, seconds=30, substeps=40)[0][-900:, 0])
    assert f4 == pytest.approx(f40, rel=0.05)
