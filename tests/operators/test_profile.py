"""HumanProfile / HumanChannel: every effect checked in isolation against its definition."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from sa_gym.operators import PROFILES, HumanChannel, HumanProfile, HumanizedOperator, apply_profile, resolve_profile


def _run(profile: HumanProfile, commands, seed=0, dt=0.1) -> np.ndarray:
    return apply_profile(np.asarray(commands, dtype=float), profile, dt=dt, seed=seed)


# -- presets and validation -----------------------------------------------------------------
def test_presets_exist_and_are_valid():
    for name in ("ideal", "expert", "novice", "laggy", "noisy", "tremor", "distracted"):
        assert PROFILES[name].name == name
        HumanChannel(PROFILES[name], dim=3, dt=0.1, seed=0)  # constructible at 10 Hz
    assert resolve_profile("Expert") is PROFILES["expert"]
    novice, expert = PROFILES["novice"], PROFILES["expert"]
    assert novice.reaction_delay > expert.reaction_delay and novice.speed < expert.speed


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"deadzone": 1.2}, r"deadzone=1\.2.*\[0, 1\)"),
        ({"reaction_delay": -0.1}, r"reaction_delay=-0\.1"),
        ({"noise_std": -1.0}, r"noise_std=-1\.0"),
        ({"recover_prob": 0.0}, r"recover_prob=0\.0.*forever"),
        ({"lapse_mode": "sleep"}, r"lapse_mode='sleep'.*freeze"),
        ({"overshoot": 1.0}, r"overshoot=1\.0"),
        ({"quantization_levels": 2.5}, r"quantization_levels=2\.5"),
        ({"speed": 0.0}, r"speed=0\.0"),
    ],
)
def test_bad_profile_fields_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        HumanProfile(**kwargs)


def test_bad_channel_arguments_raise():
    with pytest.raises(ValueError, match=r"profile='robot' is not a preset"):
        resolve_profile("robot")
    with pytest.raises(TypeError, match=r"must be a preset name"):
        resolve_profile(3)
    with pytest.raises(ValueError, match=r"noise_std=\(0\.1, 0\.2\) has 2 entries.*dim=3"):
        HumanChannel(HumanProfile(noise_std=(0.1, 0.2)), dim=3)
    with pytest.raises(ValueError, match=r"tremor_frequency=6\.0 Hz is at or above the Nyquist frequency 5 Hz"):
        HumanChannel(HumanProfile(tremor_amplitude=0.1, tremor_frequency=6.0), dim=3, dt=0.1)
    ch = HumanChannel("ideal", dim=3)
    with pytest.raises(ValueError, match=r"command shape \(2,\) does not match.*dim=\(3,\)"):
        ch.step(np.zeros(2))
    with pytest.raises(ValueError, match="NaN or inf"):
        ch.step(np.array([0.0, np.nan, 0.0]))


# -- each effect in isolation ----------------------------------------------------------------
def test_ideal_profile_is_identity_up_to_clipping():
    x = np.random.default_rng(1).uniform(-1.5, 1.5, (200, 3))
    np.testing.assert_array_equal(_run(PROFILES["ideal"], x), np.clip(x, -1, 1))


def test_deadzone_zeroes_small_commands_and_passes_large_ones():
    p = HumanProfile(deadzone=0.1)
    x = np.array([[0.05, -0.09, 0.0999], [0.2, -0.5, 0.1], [1.0, -0.1, 0.11]])
    out = _run(p, x)
    np.testing.assert_array_equal(out, [[0.0, 0.0, 0.0], [0.2, -0.5, 0.1], [1.0, -0.1, 0.11]])
    # a driver-style deadzone rescales the rest so that full deflection stays full
    out = _run(HumanProfile(deadzone=0.1, deadzone_rescale=True), np.array([[0.55, -1.0, 0.05]]))
    np.testing.assert_allclose(out, [[0.5, -1.0, 0.0]])


def test_quantisation_levels():
    levels = 4
    x = np.linspace(-1, 1, 401)[:, None]
    out = _run(HumanProfile(quantization_levels=levels), x).ravel()
    assert set(np.round(out * levels, 12)) == {-4.0, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 4.0}
    assert np.max(np.abs(out - x.ravel())) <= 0.5 / levels + 1e-12  # nearest level
    np.testing.assert_allclose(_run(HumanProfile(quantization_levels=levels), [[0.3], [0.4], [-0.13]]).ravel(),
                               [0.25, 0.5, -0.25])


@pytest.mark.parametrize("delay, dt, k", [(0.3, 0.1, 3), (0.3, 0.05, 6), (0.0, 0.1, 0), (0.1, 0.1, 1)])
def test_delay_shifts_by_exactly_k_steps(delay, dt, k):
    x = np.random.default_rng(2).uniform(-1, 1, (50, 3))
    out = _run(HumanProfile(reaction_delay=delay), x, dt=dt)
    assert HumanProfile(reaction_delay=delay).delay_steps(dt) == k
    np.testing.assert_array_equal(out[k:], x[: len(x) - k])
    np.testing.assert_array_equal(out[:k], 0.0)  # the stick rests until the person reacts


def _lapse_runs(flags: np.ndarray) -> np.ndarray:
    d = np.diff(np.concatenate([[0], flags.astype(int), [0]]))
    return np.flatnonzero(d == -1) - np.flatnonzero(d == 1)


def test_lapse_statistics_match_the_markov_chain():
    p, q = 0.02, 0.08
    prof = HumanProfile(lapse_prob=p, recover_prob=q, lapse_mode="zero")
    ch = HumanChannel(prof, dim=1, seed=5)
    n = 60_000
    flags = np.empty(n, dtype=bool)
    for t in range(n):
        ch.step(np.array([0.5]))
        flags[t] = ch.in_lapse
    # stationary distribution of the two-state chain: pi_lapse = p / (p + q) = 0.2
    assert prof.lapse_fraction == pytest.approx(0.2)
    assert abs(flags.mean() - p / (p + q)) < 0.02
    # lapse lengths are geometric with mean 1 / q = 12.5 steps; attentive spells 1 / p = 50
    runs = _lapse_runs(flags)
    assert abs(runs.mean() - 1.0 / q) / (1.0 / q) < 0.1
    gaps = _lapse_runs(~flags)
    assert abs(gaps.mean() - 1.0 / p) / (1.0 / p) < 0.1


def test_lapse_modes_zero_and_freeze():
    x = np.linspace(-0.9, 0.9, 3000)[:, None] * np.ones((1, 2))
    zero = HumanChannel(HumanProfile(lapse_prob=0.05, recover_prob=0.2, lapse_mode="zero"), dim=2, seed=3)
    freeze = HumanChannel(HumanProfile(lapse_prob=0.05, recover_prob=0.2, lapse_mode="freeze"), dim=2, seed=3)
    zflags, fflags, zout, fout = [], [], [], []
    for row in x:
        zout.append(zero.step(row))
        zflags.append(zero.in_lapse)
        fout.append(freeze.step(row))
        fflags.append(freeze.in_lapse)
    zout, fout, zflags, fflags = map(np.asarray, (zout, fout, zflags, fflags))
    assert 0 < zflags.sum() < len(x) and np.array_equal(zflags, fflags)  # same seed, same chain
    np.testing.assert_array_equal(zout[zflags], 0.0)
    np.testing.assert_array_equal(zout[~zflags], x[~zflags])
    # freeze: during a lapse the command holds the last attentive value
    for t in np.flatnonzero(fflags):
        last = t - 1
        while fflags[last]:
            last -= 1
        np.testing.assert_array_equal(fout[t], x[last])


def test_white_noise_is_seeded_with_the_right_std():
    prof = HumanProfile(noise_std=(0.1, 0.2, 0.0))
    x = np.zeros((20_000, 3))
    a, b, c = _run(prof, x, seed=7), _run(prof, x, seed=7), _run(prof, x, seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_allclose(a.std(axis=0), [0.1, 0.2, 0.0], atol=0.005)
    assert abs(np.corrcoef(a[:-1, 0], a[1:, 0])[0, 1]) < 0.03  # white: no lag-1 correlation


def test_coloured_noise_is_the_ar1_of_the_ou_process():
    tau, sigma, dt = 0.8, 0.1, 0.1
    x = np.zeros((40_000, 1))
    out = _run(HumanProfile(ou_std=sigma, ou_tau=tau), x, seed=11, dt=dt).ravel()
    assert out.std() == pytest.approx(sigma, rel=0.06)
    for lag in (1, 3):
        r = np.corrcoef(out[:-lag], out[lag:])[0, 1]
        assert r == pytest.approx(math.exp(-lag * dt / tau), abs=0.03)


def test_tremor_has_its_frequency():
    n, dt = 2000, 0.1
    out = _run(HumanProfile(tremor_amplitude=0.2, tremor_frequency=3.0), np.zeros((n, 1)), dt=dt).ravel()
    freqs = np.fft.rfftfreq(n, dt)
    assert freqs[np.argmax(np.abs(np.fft.rfft(out)))] == pytest.approx(3.0, abs=0.01)
    assert np.max(np.abs(out)) == pytest.approx(0.2, abs=0.005)


def test_overshoot_follows_the_second_order_step_response():
    m, f, dt = 0.25, 1.2, 0.1
    prof = HumanProfile(overshoot=m, overshoot_frequency=f)
    out = _run(prof, np.full((60, 1), 0.5), dt=dt).ravel()
    # closed-form step response of y'' = w^2 (r - y) - 2 zeta w y', sampled at k * dt
    zeta = -math.log(m) / math.sqrt(math.pi ** 2 + math.log(m) ** 2)
    w = 2 * math.pi * f
    wd = w * math.sqrt(1 - zeta ** 2)
    t = dt * np.arange(1, 61)
    ref = 0.5 * (1 - np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t)))
    np.testing.assert_allclose(out, ref, atol=1e-9)
    # its continuous peak is (1 + M) times the step
    tp = math.pi / wd
    peak = 0.5 * (1 - math.exp(-zeta * w * tp) * (math.cos(wd * tp) + zeta / math.sqrt(1 - zeta ** 2) * math.sin(wd * tp)))
    assert peak == pytest.approx(0.5 * (1 + m), rel=1e-9)
    assert out[-1] == pytest.approx(0.5, abs=1e-3)


def test_channel_reset_restarts_the_same_stream_and_pickles():
    ch = HumanChannel("novice", dim=3, seed=4)
    x = np.random.default_rng(0).uniform(-1, 1, (100, 3))
    first = np.array([ch.step(r) for r in x])
    ch.reset(4)
    again = np.array([ch.step(r) for r in x])
    np.testing.assert_array_equal(first, again)
    ch.reset(4)
    ch2 = pickle.loads(pickle.dumps(ch))
    np.testing.assert_array_equal(np.array([ch2.step(r) for r in x]), first)
    assert np.all(np.abs(first) <= 1.0)


def test_humanized_operator_applies_the_profile_to_any_operator():
    class Constant:
        def reset(self, seed=None):
            self.seed = seed

        def act(self, obs, info):
            return np.array([0.4, -0.2])

    op = HumanizedOperator(Constant(), HumanProfile(reaction_delay=0.2), dt=0.1)
    op.reset(seed=1)
    outs = np.array([op.act(None, {}) for _ in range(5)])
    np.testing.assert_allclose(outs, [[0, 0], [0, 0], [0.4, -0.2], [0.4, -0.2], [0.4, -0.2]], atol=1e-7)
    assert op.operator.seed == 1
