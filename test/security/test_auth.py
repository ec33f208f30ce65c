"""Authenticated frames: keys, tags, the anti-replay admission, the slave's acceptance rules."""
import os
import stat
import subprocess
import sys

import numpy as np
import pytest

from followme_core.messages import Coordinates, Land, TakeOff
from followme_core.protocol import (
    Admission,
    GoTo,
    LandNow,
    Received,
    SlaveConfig,
    SlaveMachine,
    SlaveState,
    VehicleReady,
    VehicleState,
    receive_coordinates,
)
from followme_msgs_py.auth import (
    TAG_BYTES,
    KeyFileError,
    Refused,
    Signer,
    SwarmKey,
    Verifier,
    ephemeral_key,
    link_key,
    load_key,
    write_key,
)
from followme_msgs_py.codec import decode_frame, encode


def coords(seq, stamp, sender=0, x=0.0):
    return Coordinates(sender=sender, seq=seq, stamp=stamp, position=(x, 0.0, 20.0), heading=0.0)


# --- keys ------------------------------------------------------------------------------------
def test_key_file_is_written_0600_and_read_back(tmp_path):
    path = tmp_path / "swarm.key"
    key = write_key(path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert load_key(path) == key
    with pytest.raises(KeyFileError, match="already exists"):
        write_key(path)
    assert write_key(path, overwrite=True) != key
    assert key.secret.hex() not in repr(key)


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o644, 0o660])
def test_key_readable_by_others_is_refused(tmp_path, mode):
    path = tmp_path / "k"
    write_key(path)
    os.chmod(path, mode)
    with pytest.raises(KeyFileError, match="readable by others"):
        load_key(path)


@pytest.mark.parametrize("text", ["", "followme-swarm-key-v1", "followme-swarm-key-v1 abcd",
                                  "other " + "00" * 32, "followme-swarm-key-v1 " + "zz" * 32])
def test_malformed_key_file_is_refused(tmp_path, text):
    path = tmp_path / "k"
    path.write_text(text)
    os.chmod(path, 0o600)
    with pytest.raises(KeyFileError):
        load_key(path)


def test_missing_key_and_no_key_are_errors(tmp_path):
    with pytest.raises(KeyFileError, match="cannot read"):
        load_key(tmp_path / "absent")
    with pytest.raises(KeyFileError, match="no swarm key"):
        link_key("", insecure=False)
    assert link_key("", insecure=True) is None


def _followme(*args, cwd):
    return subprocess.run([sys.executable, "-c", "import sys; from followme_nodes.cli import main; sys.exit(main())",
                           *args], capture_output=True, text=True, cwd=cwd, timeout=120)


def test_cli_keys_new_and_refusal_of_a_readable_key(tmp_path):
    r = _followme("keys", "new", "swarm.key", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "fingerprint" in r.stdout and stat.S_IMODE((tmp_path / "swarm.key").stat().st_mode) == 0o600
    assert _followme("keys", "new", "swarm.key", cwd=tmp_path).returncode == 2
    os.chmod(tmp_path / "swarm.key", 0o644)
    for args in (("keys", "show", "swarm.key"),
                 ("fly", "--engine", "batch", "--key", "swarm.key", "--uavs", "2", "--duration", "5")):
        r = _followme(*args, cwd=tmp_path)
        assert r.returncode == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "readable by others" in lines[0] and "Traceback" not in r.stderr


# --- tags ------------------------------------------------------------------------------------
def test_signed_frame_verifies_and_carries_the_epoch():
    key = ephemeral_key()
    s = Signer(key, epoch=7)
    frame = s.encode(coords(1, 1.0))
    msg, tag = decode_frame(frame)
    assert len(tag) == TAG_BYTES and msg == coords(1, 1.0)
    opened = Verifier(key).open(frame)
    assert opened.msg == msg and opened.epoch == 7


def test_every_flipped_bit_fails_the_tag():
    key = ephemeral_key()
    frame = Signer(key).encode(coords(3, 2.0, x=12.5))
    v = Verifier(key, cache=0)
    for i in range(len(frame)):
        for bit in range(8):
            bad = bytearray(frame)
            bad[i] ^= 1 << bit
            with pytest.raises(Refused) as exc:
                v.open(bytes(bad))
            assert exc.value.reason in ("malformed", "bad_tag")
    assert sum(v.counters.values()) == 8 * len(frame) and v.counters["bad_tag"] > 0


def test_unsigned_and_wrong_key_frames_are_refused_by_reason():
    key = ephemeral_key()
    v = Verifier(key)
    for frame, reason in ((encode(Land(sender=0, seq=1, stamp=1.0)), "unsigned"),
                          (Signer(ephemeral_key()).encode(Land(sender=0, seq=1, stamp=1.0)), "bad_tag"),
                          (encode(Land(sender=0, seq=1, stamp=1.0), b"\x01" * 16), "bad_tag"),
                          (b"FM\x01", "malformed")):
        with pytest.raises(Refused) as exc:
            v.open(frame)
        assert exc.value.reason == reason
    assert v.counters == {"malformed": 1, "unsigned": 1, "bad_tag": 2}
    assert Verifier(None).open(encode(Land(sender=0, seq=1, stamp=1.0))).epoch is None


def test_verifier_cache_returns_the_same_result_and_failures_count_each_time():
    key = ephemeral_key()
    v = Verifier(key, cache=2)
    frames = [Signer(key, epoch=1).encode(Land(sender=0, seq=k, stamp=float(k))) for k in range(5)]
    for f in frames + frames:
        assert v.open(f).msg.seq == decode_frame(f)[0].seq
    assert len(v._cache) == 2
    for _ in range(3):
        with pytest.raises(Refused):
            v.open(b"XX" + frames[0][2:])
    assert v.counters["malformed"] == 3


# --- admission -------------------------------------------------------------------------------
def test_window_accepts_reordering_and_refuses_replays():
    a = Admission(max_age_s=2.0, window=8)
    assert a.check(0, 10, 1.0, 5, now=1.0) is None
    assert a.check(0, 12, 1.0, 5, now=1.0) is None
    assert a.check(0, 11, 1.0, 5, now=1.0) is None            # late, inside the window: once
    assert a.check(0, 11, 1.0, 5, now=1.0) == "replayed"
    assert a.check(0, 12, 1.0, 5, now=1.0) == "replayed"
    assert a.check(0, 4, 1.0, 5, now=1.0) == "replayed"       # older than the window
    assert a.check(0, 100, 1.0, 5, now=1.0) is None           # a jump clears the window
    assert a.check(0, 93, 1.0, 5, now=1.0) is None
    assert a.check(0, 92, 1.0, 5, now=1.0) == "replayed"
    assert a.check(1, 92, 1.0, 5, now=1.0) is None            # per sender
    assert a.check(0, 0xFFFFFFFF, 1.5, 6, now=1.5) is None    # (a new epoch, see below)
    assert a.check(0, 0, 1.6, 6, now=1.6) is None             # the uint32 wraps
    assert a.counters["replayed"] == 4


def test_stale_and_future_stamps_are_refused():
    a = Admission(max_age_s=1.0)
    assert a.check(0, 1, 10.0, 1, now=11.5) == "stale"
    assert a.check(0, 1, 10.0, 1, now=8.5) == "stale"
    assert a.check(0, 1, 10.0, 1, now=10.9) is None
    assert a.counters["stale"] == 2


def test_a_restarted_sender_is_followed_and_its_old_boot_refused():
    a = Admission(max_age_s=5.0)
    for k in range(1, 50):
        assert a.check(0, k, k * 0.1, epoch=111, now=k * 0.1) is None
    # restart: a new boot id, seq from 1, stamps on
    assert a.check(0, 1, 5.0, epoch=222, now=5.0) is None
    assert a.counters["restarts"] == 1
    assert a.check(0, 2, 5.1, epoch=222, now=5.1) is None
    # frames of the old boot replayed (their stamps older than the new boot's): refused, no flip-flop
    assert a.check(0, 49, 4.9, epoch=111, now=5.2) == "old_epoch"
    assert a.check(0, 3, 5.2, epoch=222, now=5.2) is None
    assert a.epoch_of(0) == 222


@pytest.mark.parametrize("bad", [dict(max_age_s=0.0), dict(window=0), dict(window=10_000)])
def test_admission_parameters_are_checked(bad):
    with pytest.raises(ValueError):
        Admission(**bad)


# --- the slave's acceptance ------------------------------------------------------------------
def _following_slave(epoch=5, uav_id=1):
    s = SlaveMachine(SlaveConfig(uav_id=uav_id, max_age_s=2.0))
    s.handle(VehicleReady(0.0))
    t = TakeOff(sender=0, seq=1, stamp=0.1, origin_lat_deg=39.0, origin_lon_deg=-0.3, position=(0.0, 0.0, 0.0),
                heading=0.0, formation=1, distance=50.0, altitude=20.0, slave_ids=(1, 2))
    s.handle(Received(0.1, t, epoch))
    s.handle(VehicleState(now=1.0, position=np.array([0.0, 0.0, 20.0]), landed=False, armed=True))
    off = s.slot_setpoint().position
    s.handle(VehicleState(now=2.0, position=np.array([off[0], off[1], 20.0]), landed=False, armed=True))
    assert s.state is SlaveState.WAIT_MASTER
    assert any(isinstance(a, GoTo) for a in s.handle(Received(2.0, coords(2, 2.0), epoch)))
    assert s.state is SlaveState.FOLLOWING
    return s


def test_slave_refuses_replays_stale_and_other_senders_but_follows_a_master_restart():
    s = _following_slave()
    assert s.handle(Received(2.1, coords(2, 2.0), 5)) == []                 # replayed
    assert s.handle(Received(6.0, coords(3, 2.5), 5)) == []                 # stale
    assert s.handle(Received(2.2, coords(9, 2.2, sender=2), 5)) == []       # not its master
    c = s.counters
    assert c["replayed"] == 1 and c["stale"] == 1 and c["foreign_master"] == 1
    assert c["coordinates_received"] == 1 and s.state is SlaveState.FOLLOWING


def test_restarted_master_is_not_locked_out():
    s = _following_slave(epoch=5)
    for k in range(3, 40):
        assert s.handle(Received(2.0 + 0.1 * k, coords(k, 2.0 + 0.1 * k), 5))
    t = 6.5
    out = s.handle(Received(t, coords(1, t, x=3.0), 6))       # restarted master: seq from 1
    assert any(isinstance(a, GoTo) for a in out) and s.counters["restarts"] == 1
    assert s.handle(Received(t + 0.1, coords(2, t + 0.1), 6))
    assert s.handle(Received(t + 0.2, coords(39, t - 0.05), 5)) == []        # old boot replayed
    assert s.counters["old_epoch"] == 1 and s.counters["duplicate"] == 0
    assert any(isinstance(a, LandNow) for a in s.handle(Received(t + 0.3, Land(sender=0, seq=3, stamp=t + 0.3), 6)))


def test_batched_coordinates_apply_the_same_acceptance():
    one = [_following_slave(uav_id=1) for _ in range(3)]
    many = [_following_slave(uav_id=1) for _ in range(3)]
    stream = [(coords(3, 2.5), 5, 2.5), (coords(3, 2.5), 5, 2.6), (coords(4, 0.1), 5, 2.7),
              (coords(1, 3.0), 6, 3.0), (coords(5, 2.9), 5, 3.1), (coords(2, 3.2), 6, 3.2)]
    for msg, epoch, now in stream:
        singles = [s.handle(Received(now, msg, epoch)) for s in one]
        res = receive_coordinates(many, msg, now, epoch)
        got = {k: [GoTo(res.setpoints.row(j))] for j, k in enumerate(res.following)}
        got.update(res.others)
        assert [len(got[k]) for k in range(3)] == [len(a) for a in singles]
    assert [s.counters for s in one] == [s.counters for s in many]
    assert one[0].counters["replayed"] == 1 and one[0].counters["stale"] == 1
    assert one[0].counters["old_epoch"] == 1 and one[0].counters["restarts"] == 1


def test_land_from_an_authentic_master_lands():
    s = _following_slave()
    out = s.handle(Received(2.5, Land(sender=0, seq=3, stamp=2.5), 5))
    assert any(isinstance(a, LandNow) for a in out)


def test_swarm_key_must_be_32_bytes():
    with pytest.raises(KeyFileError):
        SwarmKey(b"short")


def test_simulated_flight_signs_with_its_own_key_and_insecure_says_so(tmp_path):
    from followme_msgs_py.bag import BagReader
    from followme_msgs_py.carrier import carrier_payload

    tags = {}
    for flag in ("", "--insecure"):
        bag = tmp_path / f"f{flag.strip('-')}.mcap"
        r = _followme("fly", "--engine", "batch", "--uavs", "3", "--duration", "5", "--no-progress", "--bag",
                      str(bag), *([flag] if flag else []), cwd=tmp_path)
        assert r.returncode in (0, 1), r.stderr
        assert ("INSECURE" in r.stderr) == bool(flag), r.stderr
        with BagReader(bag) as reader:
            frames = [carrier_payload(d) for _t, _ts, d in reader.raw_messages(r"/uav[0-9]+/protocol_tx")]
        assert len(frames) > 5
        tags[flag] = {len(decode_frame(f)[1]) for f in frames}
    assert tags == {"": {TAG_BYTES}, "--insecure": {0}}
