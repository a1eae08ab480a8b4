"""The tlog follower (flight.tlog.TlogFollower) against a whole read (read_tlog): real
recordings written into a growing file in chunks of random sizes (boundaries inside records,
a damaged record, the file replaced), followed, and after every chunk the follower's flight is
read_tlog's flight of the bytes written so far, or both raise the same TlogError."""
import gzip
import random
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import all as mavlink

from flight.errors import TlogError
from flight.tlog import TlogFlight, TlogFollower, read_tlog
from flight.tlog_frames import STAMP_LEN, FrameWalk, type_name, x25_crc

ROOT = Path(__file__).resolve().parent.parent
FLIGHTS = ROOT / "missions" / "flights"
RECORDINGS = [
    FLIGHTS / "scene2" / "flight.tlog",  # built-in vehicle
    FLIGHTS / "px4-sih" / "corner_5p0_stock" / "flight.tlog",  # PX4 SIH, MAVLink 2 with PX4's own messages
    FLIGHTS / "px4-sih" / "zigzag_1p5" / "flight.tlog",
]


def _bytes(path: Path) -> bytes:
    return gzip.decompress(path.read_bytes()) if path.suffix == ".gz" else path.read_bytes()


def _same(a: TlogFlight, b: TlogFlight) -> None:
    ta, tb = a.track, b.track
    for name in ("t", "pos", "vel", "mission_seq", "home_offset", "truth", "global_pos"):
        x, y = getattr(ta, name), getattr(tb, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=name)
    assert (ta.phase, ta.home, ta.origin, ta.reached, ta.meta) == (tb.phase, tb.home, tb.origin, tb.reached, tb.meta)
    assert a.events == b.events
    assert list(a.counts.items()) == list(b.counts.items())  # the same counts, in the same order
    assert a.statustext == b.statustext
    assert repr(a.items) == repr(b.items)  # repr: a NaN param is not equal to itself
    assert (a.home_before_arming, a.arm_boot_ms) == (b.home_before_arming, b.arm_boot_ms)


def _agree(follower: TlogFollower, path: Path) -> bool:
    """The follower's answer is read_tlog's (a flight or the same error); True for a flight."""
    try:
        want = read_tlog(path)
    except TlogError as exc:
        with pytest.raises(TlogError) as got:
            follower.flight()
        assert str(got.value) == str(exc)
        return False
    _same(follower.flight(), want)
    return True


def _follow(src: bytes, path: Path, cuts: list[int]) -> tuple[TlogFollower, int]:
    follower, read = TlogFollower(path), 0
    path.write_bytes(b"")
    at = 0
    for cut in [*cuts, len(src)]:
        with path.open("ab") as f:
            f.write(src[at:cut])
        at = cut
        read += _agree(follower, path)
    return follower, read


def _random_cuts(n: int, k: int, rng: random.Random) -> list[int]:
    return sorted(rng.sample(range(1, n), k))


def _before_untimed(src: bytes, k: int) -> list[int]:
    """Record starts of ``k`` STATUSTEXTs: a chunk that begins with an untimed message, which
    takes the boot time of the chunk before."""
    starts = [f.start - STAMP_LEN for f in FrameWalk(src) if type_name(f.msgid) == "STATUSTEXT"]
    return starts[:: max(1, len(starts) // k)][:k]


def _as_system(src: bytes, old: int, new: int) -> bytes:
    """The log with system ``old``'s frames sent as ``new`` (PX4 SITL instance i is system
    i + 1), checksums redone."""
    out = bytearray(src)
    for f in FrameWalk(src):
        if f.system == old and f.msgid in mavlink.mavlink_map:
            at = f.start + (5 if src[f.start] == 0xFD else 3)
            out[at] = new
            crc = x25_crc(bytes(out[f.start + 1:f.payload_end]) + bytes((mavlink.mavlink_map[f.msgid].crc_extra,)))
            out[f.payload_end:f.payload_end + 2] = bytes((crc & 0xFF, crc >> 8))
    return bytes(out)


@pytest.mark.parametrize("rec", RECORDINGS, ids=lambda p: p.parent.name)
def test_followed_in_random_chunks_reads_as_the_whole_file(rec, tmp_path):
    src = _bytes(rec)
    rng = random.Random(rec.parent.name)
    # early small pieces (before the vehicle's first heartbeat, before arming), then larger
    cuts = sorted({*_random_cuts(3000, 6, rng), *_random_cuts(len(src), 14, rng), *_before_untimed(src, 4)})
    path = tmp_path / "flight.tlog"
    follower, read = _follow(src, path, cuts)
    assert read >= 8  # most pieces were a flight, not only errors
    assert path.read_bytes() == src
    _same(follower.flight(), read_tlog(path))  # asked again with nothing new: the same flight


def test_a_damaged_record_and_a_cut_inside_it(tmp_path):
    src = bytearray(_bytes(RECORDINGS[1]))
    rng = random.Random(3)
    k = len(src) // 2
    src[k:k + 40] = bytes(rng.randrange(256) for _ in range(40))  # a burst of noise mid-flight
    src[k + 5000] ^= 0x5A  # one flipped byte a little later
    src = bytes(src)
    assert read_tlog_bytes(src, tmp_path).counts.get("BAD_DATA")
    # every boundary from just before the noise to well after it, then every byte around the flip
    cuts = [k - 30, *range(k - 3, k + 320, 7), k + 4990, *range(k + 4995, k + 5020), k + 9000]
    follower, _ = _follow(src, tmp_path / "flight.tlog", cuts)
    assert follower.flight().counts["BAD_DATA"] == read_tlog_bytes(src, tmp_path).counts["BAD_DATA"]


def read_tlog_bytes(data: bytes, tmp_path: Path) -> TlogFlight:
    p = tmp_path / "whole.tlog"
    p.write_bytes(data)
    return read_tlog(p)


def test_a_replaced_or_shrunk_file_is_read_from_the_start(tmp_path):
    a, b = _bytes(RECORDINGS[0]), _bytes(RECORDINGS[1])
    path = tmp_path / "flight.tlog"
    path.write_bytes(a)
    follower = TlogFollower(path)
    _agree(follower, path)
    path.write_bytes(b[:len(b) // 2])  # shorter: written over in place
    assert _agree(follower, path)
    other = tmp_path / "other.tlog"
    other.write_bytes(b)
    other.replace(path)  # another file, longer than what was read
    assert _agree(follower, path)
    path.unlink()
    with pytest.raises(TlogError, match="no such tlog"):
        follower.flight()


def test_a_vehicle_that_is_not_system_1_is_decided_by_its_heartbeat(tmp_path):
    src = _as_system(_bytes(RECORDINGS[1]), 1, 2)
    assert read_tlog_bytes(src, tmp_path).raw.system == 2  # read_tlog reads it as system 2
    first_hb = next(f.start for f in FrameWalk(src) if type_name(f.msgid) == "HEARTBEAT" and f.system == 2)
    # the first pieces end before the vehicle's first heartbeat, the next one inside it
    _, read = _follow(src, tmp_path / "flight.tlog", [first_hb - 200, first_hb - 8, first_hb + 3,
                                                      len(src) // 3, len(src) // 2])
    assert read >= 3
