import pytest

from protocol.connection import ConnectionSpec, parse_connection


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("udpin:0.0.0.0:14550", ConnectionSpec("udpin", "0.0.0.0", 14550)),
        ("udp:127.0.0.1:14550", ConnectionSpec("udpin", "127.0.0.1", 14550)),
        ("udpout:10.0.0.2:14555", ConnectionSpec("udpout", "10.0.0.2", 14555)),
        ("tcp:localhost:5760", ConnectionSpec("tcp", "localhost", 5760)),
        ("tcpin:0.0.0.0:5762", ConnectionSpec("tcpin", "0.0.0.0", 5762)),
        ("UDPIN:127.0.0.1:1", ConnectionSpec("udpin", "127.0.0.1", 1)),
        ("udpin:[::1]:14550", ConnectionSpec("udpin", "::1", 14550)),
        ("udpin:127.0.0.1:0", ConnectionSpec("udpin", "127.0.0.1", 0)),
        ("tcpin:127.0.0.1:0", ConnectionSpec("tcpin", "127.0.0.1", 0)),
    ],
)
def test_valid_strings(url: str, expected: ConnectionSpec) -> None:
    assert parse_connection(url) == expected


def test_str_round_trips() -> None:
    for url in ("udpin:0.0.0.0:14550", "tcp:localhost:5760", "udpout:[::1]:9"):
        assert str(parse_connection(url)) == url
    assert parse_connection("udpin:1.2.3.4:5").is_listening
    assert not parse_connection("udpout:1.2.3.4:5").is_listening


@pytest.mark.parametrize(
    ("url", "complaint"),
    [
        ("serial:/dev/ttyACM0:57600", "unknown scheme 'serial'"),
        ("/dev/ttyUSB0", "unknown scheme"),
        ("udpin:localhost", "missing port"),
        ("udpin::14550", "missing host"),
        ("tcp:[]:5760", "missing host"),
        ("udpout:1.2.3.4:abc", "'abc' is not a decimal integer"),
        ("udpout:1.2.3.4:-1", "is not a decimal integer"),
        ("tcp:1.2.3.4:70000", "outside 1..65535"),
        ("udpout:1.2.3.4:0", "outside 1..65535"),
        ("tcpin:0.0.0.0:65536", "outside 0..65535"),
    ],
)
def test_bad_strings_name_the_string_and_the_problem(url: str, complaint: str) -> None:
    with pytest.raises(ValueError) as info:
        parse_connection(url)
    assert repr(url) in str(info.value)
    assert complaint in str(info.value)
