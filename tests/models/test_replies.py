"""Reply schemas and the box formats VLMs emit."""
from __future__ import annotations

import json

import pytest

from twinframe.tasks.models.foundation.http_client import ReplyError
from twinframe.tasks.models.foundation.prompts import PAPER_EXAMPLE_ANSWER, interpret_messages
from twinframe.tasks.models.foundation.replies import (
    InterpretReply,
    extract_json,
    parse_box,
    parse_json,
    parse_quadrant,
    parse_score,
)


@pytest.mark.parametrize("text, coords, expected", [
    ("[[086,540,400,760]]", "auto", (43.0, 270.0, 200.0, 380.0)),                       # CogVLM grounding
    ("The face is <ref>face</ref><box>(100,200),(300,400)</box>", "auto", (50.0, 100.0, 150.0, 200.0)),  # Qwen-VL
    ("<|object_ref_start|>face<|object_ref_end|><|box_start|>(100,200),(300,400)<|box_end|>", "auto",
     (50.0, 100.0, 150.0, 200.0)),                                                        # Qwen2-VL
    ('```json\n[{"bbox_2d": [10, 20, 300, 400], "label": "face"}]\n```', "auto", (10.0, 20.0, 300.0, 400.0)),
    ("x0=0.1, y0=0.2 ... 0.1, 0.2, 0.5, 0.6", "auto", (50.0, 100.0, 250.0, 300.0)),       # fractions
    ("120, 40, 20, 10", "pixel", (20.0, 10.0, 120.0, 40.0)),                              # swapped corners
    ("[[0,0,1200,900]]", "norm1000", (0.0, 0.0, 500.0, 450.0)),                           # clipped to the image
])
def test_box_formats(text, coords, expected):
    assert parse_box(text, 500, 500, coords) == pytest.approx(expected)


def test_box_none_and_missing():
    assert parse_box("None. The hammer is not in the image.", 100, 100) is None
    assert parse_box('{"found": false, "box": null}', 100, 100) is None
    with pytest.raises(ReplyError, match="no bounding box"):
        parse_box("It is on the left side of the hammer head.", 100, 100)
    with pytest.raises(ReplyError, match="no area"):
        parse_box("[[500,500,500,600]]", 100, 100)


def test_the_paper_example_is_a_valid_interpret_reply():
    r = parse_json("Sure! " + json.dumps(PAPER_EXAMPLE_ANSWER) + " Hope this helps.", InterpretReply)
    assert (r.tool, r.target, r.feature_type, r.feature_key) == ("hammer", "nail", "plane", "striking_face")


def test_interpret_reply_checks_the_relation_and_the_label_set():
    bad = dict(PAPER_EXAMPLE_ANSWER, detection_query="Where is the striking face of the hammer?")
    with pytest.raises(ReplyError, match="relation to the 'nail'"):
        parse_json(json.dumps(bad), InterpretReply)
    with pytest.raises(ReplyError, match="feature_type"):
        parse_json(json.dumps(dict(PAPER_EXAMPLE_ANSWER, feature_type="surface")), InterpretReply)
    with pytest.raises(ReplyError, match="no valid JSON"):
        extract_json('{"tool": "hammer", ')


def test_interpret_prompt_follows_the_paper():
    system, messages = interpret_messages("please drive this screw", {"tool": ["screwdriver"], "target": []})
    text = messages[0]["content"]
    for words in ("objects", "action", "plane", "edge", "vertex", "image-generation prompt", "which touches"):
        assert words in system + text
    assert "Where is 'the hammer surface which touches the nail' in the image?" in text
    assert "please drive this screw" in text and "screwdriver" in text


@pytest.mark.parametrize("text, label", [
    ("lower_left", "lower_left"), ("The lower-left quadrant.", "lower_left"), ("Upper Right", "upper_right"),
    ('{"quadrant": "lower_right"}', "lower_right"), ("left lower", "lower_left"),
    ("not recognized", "not_recognized"),
])
def test_quadrant_labels(text, label):
    assert parse_quadrant(text) == label


@pytest.mark.parametrize("text", ["orange", "upper left or lower left", "middle", ""])
def test_quadrant_outside_the_closed_set(text):
    with pytest.raises(ReplyError, match="exactly one of: upper_left, upper_right, lower_left, lower_right"):
        parse_quadrant(text)


def test_score_reply_needs_every_candidate():
    ok = '{"candidates": [{"view": 0, "score": 7, "reason": "a"}, {"view": 2, "score": 3, "reason": "b"}]}'
    assert [c.score for c in parse_score(ok, [0, 2]).candidates] == [7, 3]
    with pytest.raises(ReplyError, match=r"expected exactly one entry for each of \[0, 1, 2\]"):
        parse_score(ok, [0, 1, 2])
    with pytest.raises(ReplyError, match="less than or equal to 10"):
        parse_score('{"candidates": [{"view": 0, "score": 70, "reason": "a"}]}', [0])
