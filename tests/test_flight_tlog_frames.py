"""The tlog frame walk (flight.tlog_frames) against pymavlink's own log reader, the reference
MAVLink implementation: on real recordings (PX4 SIH, built-in vehicle, gzipped) and on damaged
copies (cut short, flipped bytes, a burst of noise), every message pymavlink reads is a frame of
the walk, in the same order, from the same sender, and the fields the tracking report reads
straight from the payload are pymavlink's values."""
import gzip
import random
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.generator.mavcrc import x25crc

from flight.tlog import GPI_FIELDS, LPN_FIELDS, TRUTH_FIELDS, read_tlog
from flight.tlog_frames import Decoder, FrameWalk, type_name, x25_crc

ROOT = Path(__file__).resolve().parent.parent
FLIGHTS = ROOT / "missions" / "flights"
RECORDINGS = [
    FLIGHTS / "scene2" / "flight.tlog",  # built-in vehicle
    FLIGHTS / "px4-sih" / "corner_5p0_stock" / "flight.tlog",  # PX4 SIH, MAVLink 2 with PX4's own messages
    # with SIH's truth, gzipped; pymavlink takes ~10 s over it
    pytest.param(FLIGHTS / "px4-sih" / "gps-denied" / "scene2-seed1" / "flight.tlog.gz", marks=pytest.mark.slow),
]
FIELDS = {"LOCAL_POSITION_NED": LPN_FIELDS, "GLOBAL_POSITION_INT": GPI_FIELDS, "HIL_STATE_QUATERNION": TRUTH_FIELDS}


def _bytes(path: Path) -> bytes:
    return gzip.decompress(path.read_bytes()) if path.suffix == ".gz" else path.read_bytes()


def _pymavlink_messages(path: Path) -> list:
    conn = mavutil.mavlink_connection(str(path), robust_parsing=True)
    out = []
    while (msg := conn.recv_match()) is not None:
        if msg.get_type() != "BAD_DATA":
            out.append(msg)
    conn.close()
    return out


def _damaged(tmp_path: Path) -> list[Path]:
    src = _bytes(RECORDINGS[0])[:400_000]  # the first half of the flight: take-off and the first legs
    rng = random.Random(7)
    out = []
    for i, cut in enumerate((len(src) // 2 + 5,)):
        out.append(tmp_path / f"cut{i}.tlog")
        out[-1].write_bytes(src[:cut])
    flipped = bytearray(src)
    for _ in range(12):
        flipped[rng.randrange(len(flipped))] ^= 0x5A
    out.append(tmp_path / "flipped.tlog")
    out[-1].write_bytes(bytes(flipped))
    noisy = bytearray(src)
    k = len(noisy) // 3
    noisy[k:k + 300] = bytes(rng.randrange(256) for _ in range(300))
    out.append(tmp_path / "noise.tlog")
    out[-1].write_bytes(bytes(noisy))
    return out


def _key(name: str, system: int, component: int) -> tuple:
    # pymavlink leaves an unknown message's sender unset (0, 0)
    return (name,) if name.startswith("UNKNOWN_") else (name, system, component)


def _matched(path: Path, plain: Path) -> tuple[list, list, list]:
    """(frames, pymavlink's messages, for each message the index of its frame): each message
    matched to the next frame of the same kind and sender."""
    frames = list(FrameWalk(_bytes(path)))
    ref = _pymavlink_messages(plain)
    keys = [_key(type_name(f.msgid), f.system, f.component) for f in frames]
    at, index = 0, []
    for m in ref:
        k = _key(m.get_type(), m.get_srcSystem(), m.get_srcComponent())
        while at < len(keys) and keys[at] != k:
            at += 1
        assert at < len(keys), f"{path.name}: pymavlink's message {k} is not among the frames"
        index.append(at)
        at += 1
    return frames, ref, index


def _check_fields(data: bytes, frames: list, ref: list, index: list) -> int:
    decoder = Decoder(data)
    checked = 0
    for i, m in zip(index, ref, strict=True):
        f = frames[i]
        assert decoder.boot_ms(f) == getattr(m, "time_boot_ms", None)
        names = FIELDS.get(m.get_type())
        if names:
            assert decoder.fields(f, names) == tuple(getattr(m, k) for k in names)
            checked += 1
    return checked


@pytest.mark.parametrize("path", RECORDINGS, ids=["builtin/scene2", "px4-sih/corner", "px4-sih/gps-denied-gz"])
def test_every_message_pymavlink_reads_is_a_frame_with_its_fields(path, tmp_path):
    plain = path
    if path.suffix == ".gz":  # pymavlink reads plain files only
        plain = tmp_path / "flight.tlog"
        plain.write_bytes(_bytes(path))
    frames, ref, index = _matched(path, plain)
    assert len(frames) == len(ref)  # a clean log: the same messages, one for one
    assert _check_fields(_bytes(path), frames, ref, index) > 1000


def test_damaged_logs_read_as_pymavlink_reads_them(tmp_path):
    """Every message pymavlink recovers is a frame of the walk, with the same fields; the walk
    may keep a few more (frames next to the damage whose checksums are good)."""
    for path in _damaged(tmp_path):
        frames, ref, index = _matched(path, path)
        assert len(ref) <= len(frames) <= len(ref) + 20
        _check_fields(path.read_bytes(), frames, ref, index)
        walk = FrameWalk(path.read_bytes())
        list(walk)
        if path.name.startswith("cut"):
            assert walk.bad_records == 0  # a log cut short is not damaged data
        else:
            assert walk.bad_records > 0
        assert read_tlog(path).track.t.size > 100


def test_checksum_is_mavlinks_x25():
    rng = random.Random(1)
    for n in (0, 1, 2, 9, 40, 255, 280):
        data = bytes(rng.randrange(256) for _ in range(n))
        assert x25_crc(data) == x25crc(data).crc
