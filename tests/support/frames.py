"""MAVLink 1/2 framing for the test proxies: frame boundaries and rotor-speed stamps.

The proxies of :mod:`support.fault_proxy` and :mod:`support.stream_proxy` must place every
frame on the flight clock without slowing the fake autopilot that shares their process, so
they read headers rather than decoding each message with pymavlink (~40 us a message, enough
to delay the sender under load). ``tests/test_support_frames.py`` checks these functions
against pymavlink's parser.
"""

from __future__ import annotations

import struct

__all__ = ["esc_stamp_us", "frame_size", "msg_id", "split_frames"]

MSG_ATTITUDE = 30
MSG_ESC_STATUS = 291
MSG_ESC_TELEMETRY_1_TO_4 = 11030
_V2, _V1 = 0xFD, 0xFE
_V2_HEADER = 10
_V1_HEADER = 6


def frame_size(data: bytes | bytearray, off: int = 0) -> int | None:
    """Length of the MAVLink frame starting at ``data[off]`` (v2 with its signature, or v1),
    from its header alone; None when ``data[off]`` is no start byte or the header is cut."""
    if len(data) < off + 3:
        return None
    if data[off] == _V2:
        return _V2_HEADER + data[off + 1] + 2 + (13 if data[off + 2] & 0x01 else 0)
    if data[off] == _V1:
        return _V1_HEADER + data[off + 1] + 2
    return None


def msg_id(data: bytes | bytearray, off: int = 0) -> int | None:
    """Message id of the frame at ``data[off]`` (None when its header is cut or no frame)."""
    if len(data) >= off + _V2_HEADER and data[off] == _V2:
        return data[off + 7] | data[off + 8] << 8 | data[off + 9] << 16
    if len(data) >= off + _V1_HEADER and data[off] == _V1:
        return data[off + 5]
    return None


def _payload(data: bytes | bytearray, off: int, size: int) -> bytes:
    """The first ``size`` payload bytes of the frame at ``off``, zero-padded: MAVLink 2 trims
    trailing zero bytes of a payload."""
    header = _V2_HEADER if data[off] == _V2 else _V1_HEADER
    n = min(size, data[off + 1])
    return (bytes(data[off + header : off + header + n]) + bytes(size))[:size]


def esc_stamp_us(data: bytes | bytearray) -> int | None:
    """Sender stamp (us) of a rotor-speed datagram or frame, None for anything else:
    ``time_usec`` of an ESC_STATUS frame (PX4 style), or ``time_boot_ms`` of an ATTITUDE
    frame followed by an ESC_TELEMETRY_1_TO_4 frame (ArduPilot style: the ATTITUDE is the
    clock of the unstamped rotor speeds sent with it)."""
    mid = msg_id(data)
    if mid == MSG_ESC_STATUS:
        return int(struct.unpack("<Q", _payload(data, 0, 8))[0])
    if mid == MSG_ATTITUDE:
        nxt = frame_size(data)
        if nxt is not None and msg_id(data, nxt) == MSG_ESC_TELEMETRY_1_TO_4:
            return int(struct.unpack("<I", _payload(data, 0, 4))[0]) * 1000
    return None


def split_frames(buf: bytearray) -> list[bytes]:
    """Removes the complete frames at the head of ``buf`` and returns them; a partial frame
    stays for more bytes. Bytes that start no frame are skipped (a clean stream has none)."""
    frames: list[bytes] = []
    i = 0
    while i < len(buf):
        if buf[i] not in (_V2, _V1):
            i += 1
            continue
        size = frame_size(buf, i)
        if size is None or len(buf) < i + size:
            break
        frames.append(bytes(buf[i : i + size]))
        i += size
    del buf[:i]
    return frames
