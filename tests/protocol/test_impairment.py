"""Link impairment: the statistics it promises, repeatability, and delays in sim time."""
import asyncio

import pytest

from protocol.impairment import Impairment, ImpairmentConfig


def run_through(config: ImpairmentConfig, count: int, *, time_scale: float = 1.0, seed=None):
    async def body():
        loop = asyncio.get_running_loop()
        arrivals: list[tuple[float, bytes]] = []
        imp = Impairment(config, seed=seed, time_scale=time_scale)
        start = loop.time()
        for i in range(count):
            imp.process(i.to_bytes(4, "big"), lambda p: arrivals.append((loop.time() - start, p)))
            await asyncio.sleep(0)
        await asyncio.sleep(0.3)
        return imp, arrivals
    return asyncio.run(body())


def test_loss_rate_and_repeatability():
    config = ImpairmentConfig(loss=0.2, seed=5)
    imp, arrivals = run_through(config, 5000)
    assert imp.dropped / 5000 == pytest.approx(0.2, abs=0.02)
    assert len(arrivals) == 5000 - imp.dropped
    _, again = run_through(config, 5000)
    assert [p for _, p in again] == [p for _, p in arrivals]


def test_duplicates():
    imp, arrivals = run_through(ImpairmentConfig(duplicate=0.1, seed=1), 3000)
    assert len(arrivals) == 3000 + imp.duplicated
    assert imp.duplicated / 3000 == pytest.approx(0.1, abs=0.02)


def test_latency_is_in_sim_time_scaled_to_wall_time():
    # 100 ms ± 30 ms of sim time at speedup 10 is 10 ms ± 3 ms of wall time.
    _, arrivals = run_through(ImpairmentConfig(latency_s=0.1, jitter_s=0.03, seed=2), 200, time_scale=0.1)
    delays = [t for t, _ in arrivals]
    assert len(delays) == 200
    assert 0.006 < min(delays) and max(delays) < 0.06


def test_reordering_lets_later_packets_overtake():
    imp, arrivals = run_through(ImpairmentConfig(reorder=0.1, seed=3), 500, time_scale=1.0)
    order = [int.from_bytes(p, "big") for _, p in arrivals]
    assert sorted(order) == list(range(500)) and order != sorted(order)
    assert imp.reordered > 20


@pytest.mark.parametrize("kwargs", [{"loss": 1.5}, {"latency_s": -1.0}, {"reorder": float("nan")}])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        ImpairmentConfig(**kwargs)


async def test_an_impaired_udp_link_loses_and_delays_both_ways() -> None:
    from protocol.dialect import mavlink
    from tests.protocol.helpers import heartbeat, link_pool, vehicle_and_gcs

    at_vehicle: list[float] = []
    at_gcs: list[float] = []
    loop = asyncio.get_running_loop()
    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_, on_message=lambda m: at_vehicle.append(loop.time()))
        gcs._on_message = lambda m: at_gcs.append(loop.time())
        # 40 ms of sim time at speedup 2: 20 ms of wall time each way.
        vehicle.impair(ImpairmentConfig(loss=0.3, latency_s=0.04, seed=9), seed=1, time_scale=0.5)
        gcs.send(heartbeat())  # the vehicle learns its peer (unless this one is lost: send a few)
        await asyncio.sleep(0.1)
        sent_at = loop.time()
        for i in range(300):
            gcs.send(heartbeat())
            vehicle.send(mavlink.MAVLink_system_time_message(0, 0))
            if i % 20 == 19:
                await asyncio.sleep(0.005)  # bursts small enough for the kernel's socket buffers
        await asyncio.sleep(0.1)
        assert vehicle.rx_impairment.dropped + len(at_vehicle) == 301
        assert 0.2 < vehicle.rx_impairment.dropped / 301 < 0.4
        assert 0.2 < vehicle.tx_impairment.dropped / 300 < 0.4
        assert len(at_gcs) == 300 - vehicle.tx_impairment.dropped
        assert min(at_gcs) - sent_at >= 0.018
        assert min(t for t in at_vehicle if t > sent_at) - sent_at >= 0.018
        # What the impairment drops never reaches the socket: the peer sees it as sequence loss.
        assert gcs.stats.rx_packets == len(at_gcs)
