"""A child process for the live tests: a team member, a rogue or a replaying eavesdropper.

Run as `python node.py ROLE ...`. It prints one JSON object per line on stdout (what it saw)
and logs on stderr; it always exits by itself after `--lifetime` seconds, so a test that loses
track of it still leaves nothing behind for long.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import threading
import time
from typing import Any

import zenoh

from bnmrta.runtime.base import Message, Performative
from bnmrta.runtime.live import LiveRuntime, TransportConfig
from bnmrta.runtime.wire import LIVELINESS_TOPIC, encode_message, load_team_key

_out_lock = threading.Lock()


def emit(**event: Any) -> None:
    with _out_lock:
        sys.stdout.write(json.dumps(event) + "\n")
        sys.stdout.flush()


def transport(args: argparse.Namespace) -> TransportConfig:
    return TransportConfig(
        listen=[args.listen] if args.listen else None,
        connect=[args.connect] if args.connect else None,
    )


def raw_session(args: argparse.Namespace) -> zenoh.Session:
    """A plain zenoh session: what an outsider without the team key can open."""
    return zenoh.open(transport(args).to_zenoh())


def run_member(args: argparse.Namespace) -> None:
    """Bid `--bid` on every CFP, report awards, presence and everything received."""
    rt = LiveRuntime(args.mission, args.node, load_team_key(), transport=transport(args),
                     epoch=args.epoch)
    me = f"{args.node}/mrta"

    def seen(msg: Message) -> None:
        emit(ev="msg", performative=msg.performative.value, sender=msg.sender,
             topic=msg.topic, content=msg.content, receiver=msg.receiver,
             thread=threading.current_thread().name)

    def on_cfp(msg: Message) -> None:
        seen(msg)
        if msg.performative is Performative.CFP:
            rt.publish(Message(Performative.PROPOSE, me, "bid",
                               {"task": msg.content.get("task"), "bid": args.bid},
                               receiver=msg.sender, in_reply_to=msg.msg_id,
                               conversation_id=msg.conversation_id))

    def on_award(msg: Message) -> None:
        seen(msg)
        if msg.performative is Performative.ACCEPT and msg.content.get("winner") == me:
            emit(ev="awarded", task=msg.content.get("task"), at=rt.now())

    def on_presence(msg: Message) -> None:
        emit(ev="presence", node=msg.content["node"], alive=msg.content["alive"], at=rt.now())

    rt.subscribe(me, "cfp", on_cfp)
    rt.subscribe(me, "award", on_award)
    rt.subscribe(me, "bid", seen)
    rt.subscribe(me, LIVELINESS_TOPIC, on_presence)
    rt.start()
    emit(ev="ready", node=args.node, boot=rt.boot, epoch=rt.epoch)
    signal.signal(signal.SIGTERM, lambda *_: rt.stop())
    try:
        rt.wait(args.lifetime)
    finally:
        emit(ev="rejected", counts=rt.verifier.rejected)
        rt.close(timeout=3.0)


def _team_messages(args: argparse.Namespace) -> list[Message]:
    cfp, bid, award = args.topics.split(",")
    return [
        Message(Performative.CFP, "rogue/mrta", cfp, {"task": "T-evil", "tasks": ["T1"]}),
        Message(Performative.PROPOSE, "rogue/mrta", bid, {"task": "T1", "bid": 1.0},
                receiver=args.victim),
        Message(Performative.ACCEPT, "rogue/mrta", award,
                {"task": "T1", "winner": "A/mrta", "assignments": {"T1": ["R9"]}}),
    ]


def run_rogue(args: argparse.Namespace) -> None:
    """Inject tasks, bids and awards: signed with a wrong key, and unsigned; fake a member."""
    wrong = LiveRuntime(args.mission, "rogue", b"not-the-team-key-0123456789",
                        transport=transport(args), epoch=time.time()).start()
    raw = raw_session(args)
    prefix = f"bnmrta/{args.mission}"
    token = raw.liveliness().declare_token(f"{prefix}/alive/R9/0123456789abcdef/{'0' * 32}")
    deadline = time.monotonic() + args.lifetime
    while wrong.peers() == 0 and time.monotonic() < deadline:  # someone to inject into
        time.sleep(0.05)
    time.sleep(0.3)
    emit(ev="ready", node="rogue")
    for _ in range(args.count):
        if time.monotonic() > deadline:
            break
        for msg in _team_messages(args):
            wrong.publish(msg)
            key = (f"{prefix}/all/{msg.topic}" if msg.receiver is None
                   else f"{prefix}/to/{msg.receiver.split('/')[0]}/{msg.topic}")
            raw.put(key, encode_message(msg))
        time.sleep(args.interval)
    emit(ev="done")
    time.sleep(min(1.0, args.lifetime))
    token.undeclare()  # type: ignore[no-untyped-call]
    wrong.close(timeout=3.0)
    raw.close()  # type: ignore[no-untyped-call]


def run_replayer(args: argparse.Namespace) -> None:
    """Record the first signed award frame on the team's key space, then send it again,
    verbatim and tampered."""
    raw = raw_session(args)
    got = threading.Event()
    captured: list[tuple[str, bytes]] = []

    def on_sample(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if not captured and key.endswith("/award"):
            captured.append((key, sample.payload.to_bytes()))
            got.set()

    sub = raw.declare_subscriber(f"bnmrta/{args.mission}/**", on_sample)
    emit(ev="ready", node="replayer")
    if got.wait(args.lifetime):
        key, frame = captured[0]
        emit(ev="captured", key=key)
        tampered = frame.replace(b'"winner":"A/mrta"', b'"winner":"B/mrta"')
        for _ in range(args.count):
            raw.put(key, frame)
            raw.put(key, tampered)
            time.sleep(0.05)
        emit(ev="done", tampered=tampered != frame)
        time.sleep(min(1.0, args.lifetime))
    sub.undeclare()  # type: ignore[no-untyped-call]
    raw.close()  # type: ignore[no-untyped-call]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("role", choices=["member", "rogue", "replayer"])
    p.add_argument("--mission", default="test")
    p.add_argument("--node", default="A")
    p.add_argument("--listen")
    p.add_argument("--connect")
    p.add_argument("--epoch", type=float)
    p.add_argument("--bid", type=float, default=0.5)
    p.add_argument("--count", type=int, default=5)
    p.add_argument("--lifetime", type=float, default=60.0)
    p.add_argument("--topics", default="cfp,bid,award")
    p.add_argument("--victim", default="obs/mrta")
    p.add_argument("--interval", type=float, default=0.1)
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format=f"%(name)s %(levelname)s [{args.node}] %(message)s")
    {"member": run_member, "rogue": run_rogue, "replayer": run_replayer}[args.role](args)
    sys.stdout.flush()
    os._exit(0)  # do not wait on zenoh's background threads


if __name__ == "__main__":
    main()
