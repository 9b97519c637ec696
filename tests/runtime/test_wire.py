"""Wire encoding and authentication, in one process: what is accepted, what is rejected, why."""

from __future__ import annotations

import logging
import os
import stat
from pathlib import Path

import pytest

from bnmrta.runtime.base import Message, Performative
from bnmrta.runtime.wire import (
    KEY_ENV,
    MAC_LEN,
    MAGIC,
    Rejected,
    Signer,
    Verifier,
    WireError,
    encode_message,
    generate_team_key,
    liveliness_message,
    load_team_key,
    message_from_dict,
    message_to_dict,
    roundtrip,
)

KEY = b"k" * 32


def cfp(**content: object) -> Message:
    return Message(Performative.CFP, "R1/mrta", "cfp", {"task": "T1", **content},
                   conversation_id="c1", msg_id="m7", sent_at=1.5)


class Clock:
    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_message_roundtrip_keeps_every_field() -> None:
    msg = Message(Performative.ACCEPT, "R1/mrta", "award", {"task": "T1", "xs": [1, 2.5]},
                  receiver="R2", conversation_id="c", in_reply_to="m1", msg_id="m2",
                  sent_at=3.25)
    assert message_from_dict(message_to_dict(msg)) == msg
    assert roundtrip(msg) == msg
    assert message_to_dict(msg)["performative"] == "accept-proposal"


def test_roundtrip_shows_what_json_changes() -> None:
    assert roundtrip(cfp(pose=(1, 2))).content["pose"] == [1, 2]
    with pytest.raises(WireError, match="not JSON-serialisable"):
        encode_message(cfp(bad={1, 2}))
    with pytest.raises(WireError, match="not JSON-serialisable"):
        Signer(KEY, "R1").seal(cfp(x=float("nan")))


def test_encoding_is_canonical() -> None:
    a = Message(Performative.INFORM, "R1", "t", {"b": 1, "a": 2})
    b = Message(Performative.INFORM, "R1", "t", {"a": 2, "b": 1})
    assert encode_message(a) == encode_message(b)
    assert b'"content":{"a":2,"b":1}' in encode_message(a)


def test_signed_frame_verifies_and_carries_sender_run_and_sequence() -> None:
    clock = Clock()
    s = Signer(KEY, "R1", clock=clock)
    v = Verifier(KEY, clock=clock)
    env1 = v.check(s.seal(cfp()))
    env2 = v.check(s.seal(cfp()))
    assert (env1.node, env1.boot, env1.seq, env1.ts) == ("R1", s.boot, 1, 1000.0)
    assert env2.seq == 2
    assert env1.msg == cfp()


@pytest.mark.parametrize(
    ("mutate", "reason"),
    [
        (lambda f: encode_message(cfp()), "unsigned"),
        (lambda f: b"", "unsigned"),
        (lambda f: f[: len(MAGIC)] + bytes(MAC_LEN) + f[len(MAGIC) + MAC_LEN :], "bad signature"),
        (lambda f: f.replace(b'"T1"', b'"T2"'), "bad signature"),
        (lambda f: f + b" ", "bad signature"),
    ],
)
def test_forged_frames_are_rejected(mutate: object, reason: str) -> None:
    frame = Signer(KEY, "R1").seal(cfp())
    with pytest.raises(Rejected) as e:
        Verifier(KEY).check(mutate(frame))  # type: ignore[operator]
    assert e.value.reason == reason


def test_other_key_is_a_bad_signature_naming_the_claimed_sender() -> None:
    frame = Signer(b"x" * 32, "rogue").seal(cfp())
    with pytest.raises(Rejected) as e:
        Verifier(KEY).check(frame)
    assert (e.value.sender, e.value.reason) == ("rogue", "bad signature")


def test_unsigned_frame_names_the_claimed_sender() -> None:
    with pytest.raises(Rejected) as e:
        Verifier(KEY).check(encode_message(cfp()))
    assert (e.value.sender, e.value.reason) == ("R1/mrta", "unsigned")


def test_replay_is_rejected_and_reordering_within_the_window_is_not() -> None:
    s = Signer(KEY, "R1")
    v = Verifier(KEY, window=8)
    frames = [s.seal(cfp(i=i)) for i in range(12)]
    v.check(frames[0])
    v.check(frames[5])
    v.check(frames[3])  # late, but inside the window and not seen: fine
    for f in (frames[0], frames[5], frames[3]):
        with pytest.raises(Rejected, match="replayed"):
            v.check(f)
    v.check(frames[11])
    with pytest.raises(Rejected, match="replayed"):
        v.check(frames[1])  # 11 - 1 >= window: too old to tell, so refused


def test_a_restarted_sender_is_a_new_run_and_is_accepted() -> None:
    v = Verifier(KEY)
    v.check(Signer(KEY, "R1").seal(cfp()))
    v.check(Signer(KEY, "R1").seal(cfp()))  # seq 1 again, new boot


def test_stale_and_future_frames_are_rejected() -> None:
    sender_clock, receiver_clock = Clock(1000.0), Clock(1000.0)
    s = Signer(KEY, "R1", clock=sender_clock)
    v = Verifier(KEY, max_age=30.0, clock=receiver_clock)
    old = s.seal(cfp())
    receiver_clock.t = 1031.0
    with pytest.raises(Rejected, match="stale"):
        v.check(old)
    sender_clock.t = 1062.0
    with pytest.raises(Rejected, match="stale"):
        v.check(s.seal(cfp()))
    sender_clock.t = 1031.0
    assert v.check(s.seal(cfp())).ts == 1031.0


def test_verify_logs_one_line_per_sender_and_reason_and_counts(
    caplog: pytest.LogCaptureFixture,
) -> None:
    v = Verifier(KEY)
    forged = Signer(b"x" * 32, "rogue").seal(cfp())
    with caplog.at_level(logging.WARNING, logger="bnmrta.wire"):
        assert v.verify(forged, where="bnmrta/m/all/cfp") is None
        assert v.verify(forged) is None  # suppressed: same sender and reason within 1 s
        assert v.verify(encode_message(cfp())) is None
    lines = [r.getMessage() for r in caplog.records]
    assert lines == [
        "rejected message from 'rogue' on bnmrta/m/all/cfp: bad signature",
        "rejected message from 'R1/mrta': unsigned",
    ]
    assert v.rejected == {"bad signature": 2, "unsigned": 1}


def test_tags_authenticate_liveliness_names() -> None:
    s = Signer(KEY, "R1")
    tag = s.tag("m/R1/abc")
    assert len(tag) == 32
    assert Verifier(KEY).check_tag("m/R1/abc", tag)
    assert not Verifier(KEY).check_tag("m/R2/abc", tag)
    assert not Verifier(b"y" * 32).check_tag("m/R1/abc", tag)


def test_key_from_env_and_file(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    key = generate_team_key()
    assert len(key) == 64 and int(key, 16) >= 0
    assert load_team_key(env={KEY_ENV: f" {key}\n"}) == key.encode()
    f = tmp_path / "team.key"
    f.write_text(key + "\n")
    os.chmod(f, stat.S_IRUSR | stat.S_IWUSR)
    with caplog.at_level(logging.WARNING, logger="bnmrta.wire"):
        assert load_team_key(f, env={}) == key.encode()
    assert caplog.records == []
    os.chmod(f, 0o644)
    with caplog.at_level(logging.WARNING, logger="bnmrta.wire"):
        load_team_key(f, env={})
    assert "accessible by group or others" in caplog.records[0].getMessage()


def test_missing_or_short_keys_are_refused(tmp_path: Path) -> None:
    with pytest.raises(WireError, match="BNMRTA_TEAM_KEY"):
        load_team_key(env={})
    with pytest.raises(WireError, match="at least 16"):
        load_team_key(env={KEY_ENV: "short"})
    with pytest.raises(WireError, match="cannot read"):
        load_team_key(tmp_path / "missing.key")
    with pytest.raises(WireError, match="at least 16"):
        Signer(b"short", "R1")


def test_liveliness_message_shape() -> None:
    m = liveliness_message("R3", False, 12.5)
    assert (m.performative, m.sender, m.topic, m.content, m.sent_at) == (
        Performative.INFORM, "runtime", "liveliness", {"node": "R3", "alive": False}, 12.5)
