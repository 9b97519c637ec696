"""Messages: their fields, equality, the runtime's stamp and the wire form."""

from __future__ import annotations

import pytest

from bnmrta.runtime.message import Message, Performative, node_of

ARGS = (Performative.PROPOSE, "R1/bidder", "mrta/bid", {"rates": [0.5]}, "R2/auctioneer",
        "c9", "m4")


def test_fields_are_the_arguments_in_order() -> None:
    msg = Message(*ARGS, "m12", 3.25)
    assert msg.as_dict() == dict(zip(Message.FIELDS, (*ARGS, "m12", 3.25), strict=True))
    assert list(msg.as_dict()) == list(Message.FIELDS)
    assert Message.FIELDS[:3] == ("performative", "sender", "topic")


def test_defaults_and_a_content_of_its_own() -> None:
    a = Message(Performative.INFORM, "R1/a", "t")
    b = Message(Performative.INFORM, "R1/a", "t")
    assert (a.content, a.receiver, a.conversation_id, a.in_reply_to, a.msg_id, a.sent_at) == (
        {}, None, "", "", "", 0.0)
    assert a.content is not b.content


def test_equal_only_when_every_field_is() -> None:
    base = Message(*ARGS)
    assert base == Message(*ARGS)
    for i in range(len(Message.FIELDS)):
        values = list(base.as_dict().values())
        values[i] = {"other": 1} if i == 3 else (Performative.INFORM if i == 0 else
                                                  (9.0 if i == 8 else "other"))
        assert Message(*values) != base, Message.FIELDS[i]
    assert base != "not a message"
    with pytest.raises(TypeError):
        hash(base)


def test_stamped_copies_every_field_but_the_stamp() -> None:
    msg = Message(*ARGS)
    out = msg.stamped("m7", 2.5)
    assert (out.msg_id, out.sent_at) == ("m7", 2.5)
    assert (msg.msg_id, msg.sent_at) == ("", 0.0)
    assert out.as_dict() == {**msg.as_dict(), "msg_id": "m7", "sent_at": 2.5}


def test_wire_form_is_canonical_and_round_trips() -> None:
    msg = Message(*ARGS).stamped("m7", 2.5)
    assert msg.to_json() == (
        '{"content":{"rates":[0.5]},"conversation_id":"c9","in_reply_to":"m4","msg_id":"m7",'
        '"performative":"propose","receiver":"R2/auctioneer","sender":"R1/bidder",'
        '"sent_at":2.5,"topic":"mrta/bid"}')
    back = Message.from_json(msg.to_json())
    assert back == msg and back.performative is Performative.PROPOSE


def test_repr_names_every_field() -> None:
    assert repr(Message(Performative.CFP, "R1/a", "t")) == (
        "Message(performative=<Performative.CFP: 'cfp'>, sender='R1/a', topic='t', content={}, "
        "receiver=None, conversation_id='', in_reply_to='', msg_id='', sent_at=0.0)")


def test_node_of() -> None:
    assert [node_of(e) for e in ("R3/planning", "R3", "op/ui/x")] == ["R3", "R3", "op"]
