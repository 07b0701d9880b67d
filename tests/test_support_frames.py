"""The proxies' framing helper (support.frames) against pymavlink's own parser."""

from __future__ import annotations

import random

from cbefore.sources.mavlink import load_dialect
from support.frames import esc_stamp_us, frame_size, msg_id, split_frames


def _stream() -> tuple[list[bytes], list[tuple[int, int | None]]]:
    """Frames of every kind the fake autopilot sends, MAVLink 2 (trimmed payloads, signed)
    and MAVLink 1, with the stamp each should carry."""
    d = load_dialect()
    tx = d.MAVLink(None, srcSystem=1, srcComponent=1)
    signed = d.MAVLink(None, srcSystem=1, srcComponent=1)
    signed.signing.secret_key = bytes(range(32))
    signed.signing.sign_outgoing = True
    signed.signing.timestamp = 1
    frames: list[bytes] = []
    stamps: list[tuple[int, int | None]] = []
    for k, us in enumerate((0, 1, 20_000_000, 2**40 + 7)):
        esc = tx.esc_status_encode(0, us, [0, 0, 0, 0], [0.0] * 4, [0.0] * 4)  # trims to time_usec
        frames.append(esc.pack(tx))
        stamps.append((291, us))
        att = tx.attitude_encode(us // 1000 & 0xFFFFFFFF, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
        esc_t = tx.esc_telemetry_1_to_4_encode([0] * 4, [0] * 4, [0] * 4, [0] * 4, [k] * 4, [0] * 4)
        frames += [att.pack(tx), esc_t.pack(tx)]
        stamps += [(30, None), (11030, None)]
        hb = signed.heartbeat_encode(2, 12, 129, 0, 4)
        frames.append(hb.pack(signed))
        stamps.append((0, None))
        att1 = tx.attitude_encode(k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        frames.append(att1.pack(tx, force_mavlink1=True))
        stamps.append((30, None))
    return frames, stamps


def test_frame_size_and_id_match_pymavlink() -> None:
    frames, stamps = _stream()
    rx = load_dialect().MAVLink(None)
    for frame, (mid, _) in zip(frames, stamps, strict=True):
        (m,) = rx.parse_buffer(frame)
        assert m.get_msgId() == mid == msg_id(frame)
        assert frame_size(frame) == len(frame) == len(m.get_msgbuf())
    assert frame_size(b"\x00\x01\x02") is None and frame_size(b"\xfd") is None


def test_esc_stamp_of_datagrams() -> None:
    frames, stamps = _stream()
    rx = load_dialect().MAVLink(None)
    for i, (frame, (mid, us)) in enumerate(zip(frames, stamps, strict=True)):
        if mid == 291:
            assert esc_stamp_us(frame) == us == int(rx.parse_buffer(frame)[0].time_usec)
        if mid == 30 and frame[0] == 0xFD:  # ArduPilot: ATTITUDE + ESC_TELEMETRY together
            datagram = frame + frames[i + 1]
            att = rx.parse_buffer(datagram)[0]
            assert esc_stamp_us(datagram) == int(att.time_boot_ms) * 1000
            assert esc_stamp_us(frame) is None  # alone it stamps nothing
        if mid in (0, 11030):
            assert esc_stamp_us(frame) is None


def test_split_frames_of_a_chunked_stream() -> None:
    frames, _ = _stream()
    data = b"".join(frames)
    rng = random.Random(0)
    buf = bytearray()
    got: list[bytes] = []
    i = 0
    while i < len(data):
        n = rng.randint(1, 40)
        buf += data[i : i + n]
        i += n
        got += split_frames(buf)
    assert got == frames and not buf
