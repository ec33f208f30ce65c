"""Radio channel models: loss statistics, determinism, airtime."""
import numpy as np
import pytest

from followme_core.channel import ChannelModel, airtime_s, hash_uniform, wifi_5ghz_loss


def test_wifi_curve_values():
    assert wifi_5ghz_loss(0.0) == 0.0
    assert wifi_5ghz_loss(100.0) == pytest.approx(5.335e-3 + 3.395e-3)
    assert wifi_5ghz_loss(2000.0) == 1.0


@pytest.mark.parametrize("d", [200.0, 600.0, 1000.0])
def test_wifi_loss_rate_matches_p_of_d(d):
    ch = ChannelModel("wifi_5ghz", seed=7)
    n_rx = 400
    rx = np.arange(1, n_rx + 1)
    pos = np.tile([d, 0.0, 0.0], (n_rx, 1))
    lost = 0
    seconds = 50
    for t in range(seconds):
        lost += (~ch.transmit(0, [0, 0, 0], rx, pos, t + 0.3, 54).delivered).sum()
    p = float(wifi_5ghz_loss(d))
    n = n_rx * seconds
    assert lost / n == pytest.approx(p, abs=4 * np.sqrt(p * (1 - p) / n) + 1e-3)


def test_link_state_is_constant_within_a_second_and_redrawn_after():
    ch = ChannelModel("wifi_5ghz", seed=3)
    rx = np.arange(1, 2001)
    pos = np.tile([800.0, 0.0, 0.0], (len(rx), 1))
    a = ch.transmit(0, [0, 0, 0], rx, pos, 12.1, 54).delivered
    b = ch.transmit(0, [0, 0, 0], rx, pos, 12.9, 54).delivered
    c = ch.transmit(0, [0, 0, 0], rx, pos, 13.1, 54).delivered
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_deterministic_for_a_seed_and_independent_of_call_order():
    u1 = hash_uniform(5, np.arange(10), 3)
    u2 = hash_uniform(5, np.arange(10)[::-1], 3)[::-1]
    assert np.array_equal(u1, u2)
    assert not np.array_equal(u1, hash_uniform(6, np.arange(10), 3))
    assert np.all((u1 >= 0) & (u1 < 1))


def test_fixed_range_and_unrestricted():
    rx = np.array([1, 2])
    pos = np.array([[799.0, 0, 0], [0, 801.0, 0]])
    assert ChannelModel("fixed_range").transmit(0, [0, 0, 0], rx, pos, 0.0, 10).delivered.tolist() == [True, False]
    assert ChannelModel("unrestricted").transmit(0, [0, 0, 0], rx, pos * 100, 0.0, 10).delivered.all()


def test_airtime_and_extra_latency():
    assert airtime_s(54) == pytest.approx(20e-6 + 4e-6 * ((54 + 61) // 3))
    d = ChannelModel("unrestricted", extra_latency_s=0.05).transmit(0, [0, 0, 0], [1], [[1, 0, 0]], 0.0, 54)
    assert d.delay_s[0] == pytest.approx(0.05 + float(airtime_s(54)))


def test_bad_model_parameters():
    with pytest.raises(ValueError, match="unknown loss model"):
        ChannelModel("lte")
    with pytest.raises(ValueError):
        ChannelModel("fixed_range", range_m=-5)


def test_scalar_and_array_hash_paths_agree():
    arr = hash_uniform(9, 4, np.arange(50), 17)
    assert all(hash_uniform(9, 4, int(k), 17) == arr[k] for k in range(50))


@pytest.mark.parametrize("kind", ["unrestricted", "fixed_range", "wifi_5ghz"])
def test_transmit_one_equals_transmit(kind):
    """The one-receiver path (the uplink) decides exactly as the vectorised one."""
    rng = np.random.default_rng(4)
    ch = ChannelModel(kind, range_m=500.0, extra_latency_s=0.003, seed=9)
    pos = rng.uniform(-900, 900, (400, 3))
    mixed = 0
    for k in range(400):
        t = float(rng.uniform(0, 50))
        many = ch.transmit(0, [0.0, 0.0, 0.0], [k + 1], pos[k:k + 1], t, 40)
        ok, delay = ch.transmit_one(0, [0.0, 0.0, 0.0], k + 1, pos[k], t, 40)
        assert ok == bool(many.delivered[0]) and delay == pytest.approx(float(many.delay_s[0]), abs=0)
        mixed += ok
    if kind == "unrestricted":
        assert mixed == 400
    else:  # positions up to 1.3 km from a 500 m range: some frames delivered, some not
        assert 0 < mixed < 400
    assert airtime_s(40) == pytest.approx(float(airtime_s(np.array([40]))[0]), abs=0)
    assert wifi_5ghz_loss(321.5) == pytest.approx(float(wifi_5ghz_loss(np.array([321.5]))[0]), abs=0)
