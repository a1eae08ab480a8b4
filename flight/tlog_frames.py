"""Split a telemetry log (``.tlog``) into MAVLink frames without decoding every message.

A tlog is a sequence of records: an 8-byte big-endian host time stamp (µs) and one MAVLink 1 or
2 frame. pymavlink's file reader decodes every frame in Python (header, X.25 checksum byte by
byte, payload, message object): about 300 µs a message, 5-19 s for one recorded PX4 flight,
most of it on messages the tracking report never reads (ATTITUDE, SERVO_OUTPUT_RAW, ...).
This module walks the records with ``struct`` on the file's bytes, checks each frame's checksum
in C (``binascii.crc_hqx`` on bit-reversed bytes is MAVLink's CRC-16/MCRF4XX) and hands back
frames; the reader (``flight.tlog``) decodes only the messages it uses, with pymavlink's own
message definitions.

Damaged data: a record whose frame does not start with a MAVLink magic byte, runs past the end
of the file or fails its checksum counts as bad data, and the walk moves on byte by byte until a
record holds a frame of a known message with a good checksum (as pymavlink's robust parsing
skips to the next good message). A last record cut short ends the walk (not bad data: a log
being written, or copied while it was).

A log being written: the walk tells how far its answer is final (``FrameWalk.settled``), so
that a reader following the log (``flight.tlog.TlogFollower``) reads each byte once.
"""
from __future__ import annotations

import binascii
import re
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

# the dialect pymavlink's own log reader decodes with (``mavutil``'s default ``all``, MAVLink 2):
# it knows PX4's and ArduPilot's messages beside common's, so their checksums are checked too
from pymavlink.dialects.v20 import all as mavlink

STAMP_LEN = 8  # the tlog's host time stamp before each frame
MAGIC_V1, MAGIC_V2 = 0xFE, 0xFD
HEADER_V1, HEADER_V2 = 6, 10
SIGNATURE_LEN = 13  # MAVLink 2 signed frames (incompat flag 0x01)
_SIGNED = 0x01
#: the header length before the payload, by magic byte
_HEADER_LEN = {MAGIC_V2: HEADER_V2, MAGIC_V1: HEADER_V1}

# CRC-16/MCRF4XX is the bit-reflected CRC-CCITT: reflect each byte in, run the non-reflected
# CRC (binascii.crc_hqx, in C), reflect the 16-bit result out; 0xFFFF is its own reflection
_REVERSE8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))


def x25_crc(data: bytes) -> int:
    """MAVLink's frame checksum (X.25, CRC-16/MCRF4XX) of ``data``."""
    c = binascii.crc_hqx(data.translate(_REVERSE8), 0xFFFF)
    return _REVERSE8[c & 0xFF] << 8 | _REVERSE8[c >> 8]


def type_name(msgid: int) -> str:
    """The message's name as pymavlink's reader gives it (``UNKNOWN_<id>`` outside the dialect)."""
    msgtype = mavlink.mavlink_map.get(msgid)
    return msgtype.msgname if msgtype is not None else f"UNKNOWN_{msgid}"


@dataclass(frozen=True, slots=True)
class Frame:
    """One MAVLink frame of a tlog: its header fields and where its bytes are."""

    msgid: int
    system: int
    component: int
    start: int  # offset of the magic byte in the log's bytes
    payload_start: int
    payload_end: int  # exclusive; a MAVLink 2 payload is sent with its trailing zeros cut
    end: int  # exclusive, after checksum (and signature)


@dataclass
class FrameWalk:
    """Frames of one log and how much of it was bad data.

    ``settled``: the end of the last frame found before the walk first met a frame running past
    the end of the data (``cut_short``). Up to there the walk is final: however the log goes
    on, the same frames and bad records. After it, more bytes can complete the cut frame and
    change what follows (a record being written, or a resync candidate's length reaching past
    the end), so a reader following a growing log resumes at ``settled`` and takes the frames
    found after ``cut_short`` turned True as provisional."""

    data: bytes
    bad_records: int = 0
    settled: int = 0
    cut_short: bool = False

    def __iter__(self) -> Iterator[Frame]:
        data, n = self.data, len(self.data)
        pos = 0
        resyncing = False  # after a damaged record, until the next good frame
        while pos + STAMP_LEN < n:
            frame = _frame_at(data, pos + STAMP_LEN, n)
            if frame is None or (resyncing and frame.msgid not in mavlink.mavlink_map):
                # after damage only a known message's good checksum proves a frame; a damaged
                # last record (cut short) ends the walk without counting as bad data
                if frame is None and not self.cut_short and _runs_past(data, pos + STAMP_LEN, n):
                    self.cut_short = True
                resyncing = True
                pos += 1
                continue
            if resyncing:
                self.bad_records += 1
                resyncing = False
            yield frame
            pos = frame.end
            if not self.cut_short:
                self.settled = pos


def _frame_at(data: bytes, i: int, n: int) -> Frame | None:
    """The frame whose magic byte is at ``i``, or None when there is none or it is damaged."""
    header = _HEADER_LEN.get(data[i])
    if header is None or i + header + 2 > n:
        return None
    end = _frame_end(data, i)
    if end > n:
        return None
    if header == HEADER_V2:
        system, component = data[i + 5], data[i + 6]
        msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
    else:
        system, component, msgid = data[i + 3], data[i + 4], data[i + 5]
    p0 = i + header
    p1 = p0 + data[i + 1]
    msgtype = mavlink.mavlink_map.get(msgid)
    if msgtype is not None:
        crc = x25_crc(data[i + 1:p1] + bytes((msgtype.crc_extra,)))
        if crc != data[p1] | data[p1 + 1] << 8:
            return None
    return Frame(msgid, system, component, i, p0, p1, end)


def _runs_past(data: bytes, i: int, n: int) -> bool:
    """Whether a frame starting at ``i`` would run past the end of the data (its header or its
    length say so): with more bytes it could be a good frame."""
    header = _HEADER_LEN.get(data[i])
    if header is None:
        return False
    return i + header + 2 > n or _frame_end(data, i) > n


def _frame_end(data: bytes, i: int) -> int:
    """Where the frame whose magic byte is at ``i`` ends as its header says (exclusive, after the
    checksum and a MAVLink 2 signature): its payload length is byte 1, a signed frame's flag in
    byte 2's incompatibility flags. The header up to the checksum must be in ``data``."""
    if data[i] == MAGIC_V2:
        return i + HEADER_V2 + data[i + 1] + 2 + (SIGNATURE_LEN if data[i + 2] & _SIGNED else 0)
    return i + HEADER_V1 + data[i + 1] + 2


class Decoder:
    """Decodes chosen frames with pymavlink's message definitions: a whole message object
    (``message``), or a few fields straight from the payload (``fields``, ``boot_ms``) for the
    messages read by the thousand."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self._mav = mavlink.MAVLink(None)
        self._layouts: dict[tuple[int, tuple[str, ...]], struct.Struct | None] = {}
        self._boot: dict[int, struct.Struct | None] = {}

    def message(self, f: Frame) -> mavlink.MAVLink_message:
        """pymavlink's message object for ``f`` (its checksum was checked by the walk)."""
        return self._mav.decode(bytearray(self.data[f.start:f.end]))

    def padded_payload(self, f: Frame, size: int) -> bytes:
        """The payload with the trailing zeros MAVLink 2 leaves out restored."""
        p = self.data[f.payload_start:f.payload_end]
        return p + bytes(size - len(p)) if len(p) < size else p[:size]

    def fields(self, f: Frame, names: tuple[str, ...]) -> tuple[Any, ...]:
        """The values of ``names`` (scalar fields) of ``f``'s message, as pymavlink gives them."""
        key = (f.msgid, names)
        if key not in self._layouts:
            self._layouts[key] = _scalar_layout(f.msgid, names)
        layout = self._layouts[key]
        if layout is None:
            msg = self.message(f)
            return tuple(getattr(msg, k) for k in names)
        return layout.unpack(self.padded_payload(f, layout.size))

    def boot_ms(self, f: Frame) -> int | None:
        """The message's ``time_boot_ms``, or None when its message has no such field."""
        if f.msgid not in self._boot:
            self._boot[f.msgid] = _scalar_layout(f.msgid, ("time_boot_ms",))
        layout = self._boot[f.msgid]
        if layout is None:
            return None
        return int(layout.unpack(self.padded_payload(f, layout.size))[0])


_TOKEN = re.compile(r"(\d*)([a-zA-Z?])")


def _scalar_layout(msgid: int, names: tuple[str, ...]) -> struct.Struct | None:
    """A struct reading ``names`` (in that order) from the front of ``msgid``'s payload: pad
    bytes over the fields between. None when the message is unknown, lacks one of the names, or
    one of them is an array (decoded by pymavlink instead)."""
    msgtype = mavlink.mavlink_map.get(msgid)
    if msgtype is None:
        return None
    fmt = msgtype.unpacker.format
    order, tokens = fmt[0], _TOKEN.findall(fmt[1:])
    wire = list(msgtype.ordered_fieldnames)
    if len(tokens) != len(wire) or any(k not in wire for k in names):
        return None
    offsets, pos = {}, 0
    for name, (count, code) in zip(wire, tokens, strict=True):
        size = struct.calcsize(order + (count or "") + code)
        offsets[name] = (pos, count, code)
        pos += size
    out, at = [], 0
    for off, count, code in sorted(offsets[k] for k in names):
        if count:
            return None
        out.append(f"{off - at}x{code}" if off > at else code)
        at = off + struct.calcsize(order + code)
    ordered = sorted(names, key=lambda k: offsets[k][0])
    if list(ordered) != list(names):
        return None  # callers ask in wire order (every caller here does)
    return struct.Struct(order + "".join(out))
