"""Noise statistics, determinism and batch independence."""
import numpy as np

from controller.brain import Brain, keys_from_seeds
from controller.rng import fill_normals, gaussian, new_state


def test_generator_gives_standard_normals():
    rng = np.zeros((1, 2), dtype=np.uint64)
    rng[0, 0] = keys_from_seeds([7])[0]
    x = np.array([gaussian(rng, 0) for _ in range(100_000)])
    assert abs(x.mean()) < 0.02 and abs(x.std() - 1) < 0.02
    assert abs(np.corrcoef(x[:-1], x[1:])[0, 1]) < 0.02
    assert rng[0, 1] == 200_000


def test_rows_are_independent_of_the_batch():
    big = new_state([3, 4, 5])
    out = np.empty((3, 7))
    fill_normals(big, out)
    alone = new_state([4])
    one = np.empty((1, 7))
    fill_normals(alone, one)
    assert np.array_equal(out[1], one[0]) and not np.array_equal(out[0], out[1])


def test_noise_has_the_requested_snr():
    from controller.params import BrainParams
    p = BrainParams(noise_reference="fixed", noise_reference_power=4.0)
    assert p.noise_std == np.sqrt(4.0 / 10.0)
    assert BrainParams().noise_std == np.sqrt(0.1)  # "signal": 10 dB below each node's own input


def test_same_seed_same_numbers_and_batch_independence():
    def run(seeds):
        brain = Brain(seeds=seeds)
        for k in range(600):
            prox = np.full(len(seeds), k % 10 < 5)
            da = np.where(np.arange(len(seeds)) % 2 == 0, 1.0, -0.5) if k % 30 == 0 else None
            brain.tick(prox, da)
        return brain.state
    alone = run([5])
    again = run([5])
    batch = run([1, 2, 5, 9])
    assert alone.equals(again)
    assert alone.equals(batch.select(2))       # agent 5 in a batch == agent 5 alone, bit for bit
    assert not alone.equals(batch.select(0))


def test_signal_noise_through_initial_weights_ignores_learned_weights():
    """noise_signal_weights="initial": the SNR's signal is measured through w_init, so a brain whose
    weights have been changed draws the same noise amplitude as before; "current" measures through w."""
    import pytest
    from controller.params import BrainParams
    with pytest.raises(ValueError, match="noise_signal_weights"):
        BrainParams(noise_signal_weights="other")

    def run(setting, bump):
        brain = Brain(seeds=[11], params=BrainParams(noise_signal_weights=setting), learning=False)
        brain.state.w[0, 0, 1] *= bump       # a "learned" w12; w_init stays at 2
        ys = []
        for k in range(50):
            brain.tick(np.array([k % 10 < 5]))
            ys.append(brain.state.y[0].copy())
        return np.array(ys)

    # same weights: both settings are the same arithmetic
    assert np.array_equal(run("initial", 1.0), run("current", 1.0))
    # changed w12: node 2's noise is measured through w12 = 2 ("initial") or 6 ("current")
    a, b = run("initial", 3.0), run("current", 3.0)
    assert not np.array_equal(a, b)
