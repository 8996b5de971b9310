"""The RBF network core: exact gradients, batched evaluation, round trip of the parameters."""

import numpy as np
import pytest

from ama_pin.core.rbf import RBFNetwork, grid_centres


@pytest.fixture
def net():
    rng = np.random.default_rng(3)
    centres = grid_centres([-1, -1], [1, 1], 5)
    return RBFNetwork(centres, np.log(rng.uniform(0.3, 0.8, len(centres))),
                      rng.normal(size=(len(centres) + 1, 2)), np.array([0.5, -0.2]),
                      np.array([2.0, 3.0]), bias=True)


def _loss(n, x, y):
    return 0.5 * np.sum((y - n.predict(x)) ** 2) / len(x)


def test_gradients_match_finite_differences(net):
    """dE/dW, dE/dc, dE/dlog b equal central finite differences of the loss."""
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(40, 2)), rng.normal(size=(40, 2))
    g_w, g_c, g_b = net.gradients(x, y - net.predict(x))
    h = 1e-6
    for attr, grad in (("weights", g_w), ("centres", g_c), ("log_widths", g_b)):
        for idx in [(0,) * grad.ndim, tuple(np.array(grad.shape) - 1), tuple(s // 2 for s in grad.shape)]:
            plus, minus = net.copy(), net.copy()
            getattr(plus, attr)[idx] += h
            getattr(minus, attr)[idx] -= h
            fd = (_loss(plus, x, y) - _loss(minus, x, y)) / (2 * h)
            assert abs(fd - grad[idx]) < 1e-7 * max(1.0, abs(fd))


def test_precomputed_hidden_gives_same_gradients(net):
    """Passing h = hidden(x) changes nothing."""
    rng = np.random.default_rng(1)
    x = rng.normal(size=(30, 2))
    r = rng.normal(size=(30, 2))
    for a, b in zip(net.gradients(x, r), net.gradients(x, r, h=net.hidden(x))):
        np.testing.assert_array_equal(a, b)


def test_predict_batched_equals_predict(net):
    """The chunked in-place evaluation equals the plain one (float64) for any chunk size."""
    x = np.random.default_rng(2).normal(size=(1000, 2)) * 3
    for chunk in (7, 256, 5000):
        np.testing.assert_allclose(net.predict_batched(x, chunk), net.predict(x), atol=1e-13)


def test_far_inputs_give_zero_hidden_output(net):
    """Inputs far from every centre (exponent below the floor) give h ≈ 0, not NaN."""
    h = net.hidden(np.array([[1e4, -1e4]]))
    assert np.all(np.isfinite(h)) and np.all(h[0, :-1] < 1e-300) and h[0, -1] == 1.0


def test_arrays_round_trip(net):
    """to_arrays / from_arrays restore an identical network."""
    back = RBFNetwork.from_arrays(net.to_arrays("m_"), "m_")
    x = np.random.default_rng(4).normal(size=(10, 2))
    np.testing.assert_array_equal(back.predict(x), net.predict(x))
