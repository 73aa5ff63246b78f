"""The protocol and calibration bindings: behaviour, arrays and exceptions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from cobs import cobs

from psg import _psg_io as io

DEFAULT_TOML = Path(__file__).resolve().parents[1] / "crates" / "psg_io" / "calibration" / "default.toml"

INFO = {
    "fw_version": (1, 0, 0),
    "protocol_version": 1,
    "adc_bits": 12,
    "pwm_bits": 16,
    "n_channels": 3,
    "adc_vref_mv": 5000,
    "supply_divider_milli": 2000,
    "pwm_high_mv": 10000,
    "max_rate_hz": 1000,
    "watchdog_ms": 500,
    "overpressure_counts": 3944,
    "serial": 42,
}


def sample(seq: int, n: int = 3, base: int = 1000) -> dict:
    return {
        "type": "SAMPLE",
        "seq": seq,
        "t_us": (100_000 * seq) % 2**32,
        "n_channels": n,
        "flags": 0,
        "supply": 2048,
        "pressure": [base + c for c in range(n)],
        "flex": [2500] * n,
        "monitor": [819] * n,
        "duty": [0] * n,
    }


# --- exceptions ---------------------------------------------------------------


def test_exception_hierarchy() -> None:
    assert issubclass(io.PsgError, Exception)
    assert issubclass(io.ProtocolError, io.PsgError)
    assert issubclass(io.DeviceTimeout, io.PsgError) and issubclass(io.DeviceTimeout, TimeoutError)
    assert issubclass(io.DeviceDisconnected, io.PsgError) and issubclass(io.DeviceDisconnected, ConnectionError)
    assert issubclass(io.ConfigError, io.PsgError) and issubclass(io.ConfigError, ValueError)
    assert issubclass(io.SafetyError, io.PsgError) and issubclass(io.SafetyError, ValueError)
    assert io.DeviceTimeout.__module__ == "psg._psg_io"
    with pytest.raises(TimeoutError):
        raise io.DeviceTimeout("no INFO within 1 s")


def test_bad_crc_raises_protocol_error_with_both_values() -> None:
    raw = bytearray(cobs.decode(io.encode_message({"type": "HEARTBEAT", "seq": 1, "t_us": 2})[:-1]))
    raw[-1] ^= 0x01  # corrupt the stored CRC
    with pytest.raises(io.ProtocolError, match="CRC mismatch: computed 0x[0-9a-f]{4}, frame carries 0x[0-9a-f]{4}"):
        io.decode_frame(cobs.encode(bytes(raw)))


def test_encoders_refuse_invalid_messages() -> None:
    with pytest.raises(io.ProtocolError, match="n_channels"):
        io.encode_set_duty(1, 0, [])
    with pytest.raises(io.ProtocolError, match="n_channels"):
        io.encode_set_duty(1, 0, [1] * 7)
    with pytest.raises(OverflowError):
        io.encode_set_duty(1, 0, [70000])
    with pytest.raises(io.ProtocolError, match="too long"):
        io.encode_frame(1, 0, 0x82, bytes(53))
    with pytest.raises(io.ProtocolError, match='missing field "rate_hz"'):
        io.encode_message({"type": "START", "seq": 1, "t_us": 0})
    with pytest.raises(io.ProtocolError, match="unknown message type"):
        io.encode_message({"type": "PING", "seq": 1, "t_us": 0})
    bad = sample(1)
    bad["flex"] = [1, 2]
    with pytest.raises(io.ProtocolError, match="flex"):
        io.encode_message(bad)


# --- stream decoder -----------------------------------------------------------


def test_set_duty_helper_matches_the_generic_encoder() -> None:
    m = {"type": "SET_DUTY", "seq": 9, "t_us": 77, "duty": [0, 32768, 65535]}
    assert io.encode_set_duty(9, 77, [0, 32768, 65535]) == io.encode_message(m)
    assert io.decode_frame(io.encode_set_duty(9, 77, [0, 32768, 65535])) == m


def test_feed_split_anywhere_and_garbage_resync() -> None:
    frames = [sample(s) for s in range(5)]
    stream = (
        b"\x13\x37garbage\x00"
        + b"".join(io.encode_message(f) for f in frames[:3])
        + b"\xff" * 100
        + b"\x00"
        + b"".join(io.encode_message(f) for f in frames[3:])
    )
    dec = io.StreamDecoder()
    got = []
    for i in range(0, len(stream), 7):
        got += dec.feed(stream[i : i + 7])
    assert got == frames
    s = dec.stats
    assert s["frames"] == 5 and s["bytes"] == len(stream) and s["malformed"] + s["crc_errors"] == 2
    assert s["seq_gaps"] == 0 and dec.pending_len == 0


def test_seq_gaps_and_reset() -> None:
    dec = io.StreamDecoder()
    dec.feed(b"".join(io.encode_message(sample(s)) for s in (65534, 65535, 0, 3)))
    assert (dec.stats["seq_gaps"], dec.stats["dropped_frames"]) == (1, 2)
    dec.reset_seq()
    dec.feed(io.encode_message(sample(100)))
    assert dec.stats["seq_gaps"] == 1


def test_duplicated_and_reordered_frames_are_not_dropped_frames() -> None:
    dec = io.StreamDecoder()
    dec.feed(b"".join(io.encode_message(sample(s)) for s in (10, 11, 11, 13, 12, 14)))
    s = dec.stats
    assert (s["duplicates"], s["reordered"], s["dropped_frames"]) == (1, 1, 0), s


def test_decode_samples_returns_numpy_columns() -> None:
    stream = b"".join(io.encode_message(sample(s, base=900 + s)) for s in range(4))
    stream += io.encode_message({"type": "ACK", "seq": 4, "t_us": 1, "acked_seq": 1, "acked_type": 4})
    dec = io.StreamDecoder()
    out = dec.decode_samples(stream[:50])
    assert out["seq"].shape == (1,) and out["pressure"].shape == (1, 3)
    out2 = dec.decode_samples(stream[50:])
    assert out2["seq"].tolist() == [1, 2, 3]
    assert out2["seq"].dtype == np.uint16 and out2["t_us"].dtype == np.uint32 and out2["pressure"].dtype == np.uint16
    np.testing.assert_array_equal(out2["pressure"], [[901, 902, 903], [902, 903, 904], [903, 904, 905]])
    assert out2["other_frames"] == 1
    assert dec.count_frames(b"") == 0 and dec.stats["frames"] == 5


def test_decode_samples_of_nothing_is_empty_but_shaped() -> None:
    out = io.StreamDecoder().decode_samples(b"\x00\x01\x02")
    assert out["seq"].shape == (0,) and out["pressure"].shape[0] == 0


def test_arbitrary_bytes_never_raise() -> None:
    rng = np.random.default_rng(7)
    dec = io.StreamDecoder()
    for _ in range(50):
        dec.feed(rng.integers(0, 256, size=int(rng.integers(0, 500)), dtype=np.uint8).tobytes())
    assert dec.stats["bytes"] > 0


# --- calibration --------------------------------------------------------------


def test_calibration_file_and_default_agree() -> None:
    cal = io.Calibration.from_path(DEFAULT_TOML)
    assert cal == io.Calibration.default_gripper(3)
    assert cal.hash() == io.Calibration.default_gripper(3).hash() and len(cal.hash()) == 64
    assert cal.n_channels == 3 and cal.max_pressure_kpa == 290.0 and cal.atmospheric_kpa is None
    assert io.Calibration.from_json(cal.to_json()).hash() == cal.hash()
    assert io.Calibration.from_toml(cal.to_toml()) == cal
    assert cal.max_safe_duty(0, 10.0) == pytest.approx(0.58)


def test_calibration_errors_are_config_errors_naming_the_field(tmp_path: Path) -> None:
    with pytest.raises(io.ConfigError, match="gain_trimm"):
        io.Calibration.from_toml("[[channels]]\n[channels.pressure]\ngain_trimm = 1.0\n")
    with pytest.raises(ValueError, match=r"channels\[0\]\.flex\.r_div_ohm"):
        io.Calibration.from_toml("[[channels]]\n[channels.flex]\nr_div_ohm = 0.0\n")
    with pytest.raises(io.ConfigError, match=r"channels\[0\]\.regulator\.full_scale_kpa"):
        io.Calibration.from_json('{"channels": [{"regulator": {"full_scale_kpa": "lots"}}]}')
    with pytest.raises(io.ConfigError, match="missing.toml"):
        io.Calibration.from_path(tmp_path / "missing.toml")
    with pytest.raises(io.ConfigError, match="n_channels"):
        io.Calibration.default_gripper(0)


def test_convert_counts_to_units() -> None:
    cal = io.Calibration.default_gripper(3)
    n = 4
    supply = np.full(n, 2048, np.uint16)
    # 970 counts ≈ 1.184 V ≈ 101.3 kPa abs at 5 V; 4095 is the ADC rail.
    pressure = np.array([[970, 970, 970], [1800, 970, 970], [970, 4095, 970], [970, 970, 970]], np.uint16)
    flex = np.full((n, 3), 2286, np.uint16)  # 2.79 V: 37.3 kΩ, flat
    monitor = np.full((n, 3), 2457, np.uint16)  # 3.0 V: 250 kPa
    duty = np.array([[0, 0, 0], [13107, 0, 0], [0, 0, 0], [65535, 0, 0]], np.uint16)
    out = cal.convert(INFO, supply, pressure, flex, monitor, duty, atmospheric_kpa=[101.3])
    assert out["pressure_kpa"].shape == (n, 3) and out["pressure_kpa"].dtype == np.float64
    assert out["supply_v"] == pytest.approx(np.full(n, 5.0), abs=0.01)
    assert abs(out["pressure_kpa"][0, 0]) < 0.6
    assert out["pressure_kpa"][1, 0] == pytest.approx((1800 / 4095 * 5 / 5.0012 + 0.00842) / 0.002421 - 101.3, abs=0.2)
    assert out["pressure_saturated"].tolist() == [[False] * 3, [False] * 3, [False, True, False], [False] * 3]
    assert out["bend_deg"] == pytest.approx(np.zeros((n, 3)), abs=0.5)
    assert out["monitor_kpa"] == pytest.approx(np.full((n, 3), 250.0), abs=0.5)
    assert out["duty"][1, 0] == pytest.approx(0.2) and out["set_kpa"][1, 0] == pytest.approx(100.0)
    assert out["set_kpa"][3, 0] == pytest.approx(500.0)


def test_capture_atmospheric_and_shape_errors() -> None:
    cal = io.Calibration.default_gripper(3)
    supply = np.full(2, 2048, np.uint16)
    pressure = np.full((2, 3), 970, np.uint16)
    atm = cal.capture_atmospheric(INFO, supply, pressure, np.zeros((2, 3), np.uint16))
    assert atm.shape == (3,) and atm == pytest.approx(np.full(3, 101.3), abs=0.6)
    with pytest.raises(io.ConfigError, match="non-zero duty"):
        cal.capture_atmospheric(INFO, supply, pressure, np.ones((2, 3), np.uint16))
    with pytest.raises(io.ConfigError, match="flex has shape"):
        cal.convert(INFO, supply, pressure, np.zeros((2, 2), np.uint16), pressure, pressure)
    with pytest.raises(io.ConfigError, match="calibration has 1 channels but the board reports 3"):
        io.Calibration.default_gripper(1).convert(INFO, supply, pressure, pressure, pressure, pressure)
    with pytest.raises(io.ProtocolError, match='missing field "serial"'):
        cal.convert({k: v for k, v in INFO.items() if k != "serial"}, supply, pressure, pressure, pressure, pressure)


def test_decode_samples_pads_a_stream_whose_channel_count_changes() -> None:
    stream = (
        io.encode_message(sample(1, n=1, base=10))
        + io.encode_message(sample(2, n=3, base=20))
        + io.encode_message(sample(3, n=2, base=30))
    )
    out = io.StreamDecoder().decode_samples(stream)
    np.testing.assert_array_equal(out["pressure"], [[10, 0, 0], [20, 21, 22], [30, 31, 0]])
    np.testing.assert_array_equal(out["flex"], [[2500, 0, 0], [2500, 2500, 2500], [2500, 2500, 0]])
