import pytest

from gcs.environment.sender_clock import SenderClock


def test_the_packet_that_waited_least_sets_the_offset():
    clock = SenderClock()
    # The sender's clock is 1000 s ahead; packets wait 10 ms, then one 300 ms.
    assert clock.sample_time_s(1000.0, 0.01) == pytest.approx(0.01)
    assert clock.sample_time_s(1000.2, 0.21) == pytest.approx(0.21)
    assert clock.sample_time_s(1000.4, 0.70) == pytest.approx(0.41)  # 290 ms late: placed at its own sample time


def test_latency_floor_and_a_rebooted_sender():
    clock = SenderClock(latency_s=0.05)
    assert clock.sample_time_s(5.0, 10.0) == pytest.approx(9.95)
    assert clock.sample_time_s(0.0, 11.0) == pytest.approx(10.95)  # stamps went back: a new clock
    with pytest.raises(ValueError):
        SenderClock(latency_s=-1.0)
