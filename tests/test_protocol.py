"""The wire protocol: every example in docs/protocol.md parses; bad frames are refused clearly."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from quadteleop.app.protocol import (
    ControlMsg,
    InputMsg,
    ProtocolError,
    StateMsg,
    parse_client,
    server_adapter,
)

DOC = Path(__file__).resolve().parents[1] / "docs" / "protocol.md"
CLIENT_TYPES = {"input", "control", "filter"}


def doc_examples() -> list[dict]:
    blocks = re.findall(r"```json\n(.*?)```", DOC.read_text(), flags=re.S)
    return [json.loads(b) for b in blocks]


def test_every_example_in_the_protocol_doc_validates():
    examples = doc_examples()
    kinds = {e["type"] for e in examples}
    assert kinds >= {"input", "control", "filter", "welcome", "state", "error", "driver", "cue"}
    for ex in examples:
        if ex["type"] in CLIENT_TYPES:
            parse_client(json.dumps(ex))
        else:
            server_adapter.validate_python(ex)


def test_valid_input_and_control():
    m = parse_client('{"type":"input","seq":3,"v":1,"r":-0.5,"deadman":true,"client_time":5}')
    assert isinstance(m, InputMsg) and m.v == 1.0 and m.r == -0.5
    c = parse_client('{"type":"control","action":"take","force":true}')
    assert isinstance(c, ControlMsg) and c.force


@pytest.mark.parametrize("frame, code", [
    ("not json", "bad_json"),
    ('{"type":"input","seq":1,"v":NaN,"r":0,"deadman":true,"client_time":0}', "bad_json"),
    ('{"type":"input","seq":1,"v":Infinity,"r":0,"deadman":true,"client_time":0}', "bad_json"),
    ('{"type":"input","seq":1,"v":1.5,"r":0,"deadman":true,"client_time":0}', "out_of_range"),
    ('{"type":"input","seq":-1,"v":0,"r":0,"deadman":true,"client_time":0}', "out_of_range"),
    ('{"type":"input","seq":1,"v":"1","r":0,"deadman":true,"client_time":0}', "bad_message"),
    ('{"type":"input","seq":1,"v":0,"r":0,"deadman":1,"client_time":0}', "bad_message"),
    ('{"type":"input","seq":1,"v":0,"r":0,"client_time":0}', "bad_message"),
    ('{"type":"input","seq":1,"v":0,"r":0,"deadman":true,"client_time":0,"x":1}', "bad_message"),
    ('{"type":"teleport","x":1}', "unknown_type"),
    ("[1, 2]", "bad_message"),
    ('{"type":"control","action":"selfdestruct"}', "bad_message"),
    ('{"type":"filter","mode":"turbo"}', "bad_message"),
    ('{"type":"input","seq":1,"v":1e400,"r":0,"deadman":true,"client_time":0}', "out_of_range"),
])
def test_bad_frames_get_their_code(frame, code):
    with pytest.raises(ProtocolError) as info:
        parse_client(frame)
    assert info.value.code == code
    assert info.value.message


def test_error_keeps_the_seq_when_it_can():
    with pytest.raises(ProtocolError) as info:
        parse_client('{"type":"input","seq":77,"v":3,"r":0,"deadman":true,"client_time":0}')
    assert info.value.seq == 77


def test_state_model_requires_the_core_fields():
    ex = next(e for e in doc_examples() if e["type"] == "state")
    StateMsg.model_validate(ex)
    for key in ("raw", "filtered", "robot", "safety", "driver", "filter", "loop", "echo"):
        broken = {k: v for k, v in ex.items() if k != key}
        with pytest.raises(ValueError):
            StateMsg.model_validate(broken)
