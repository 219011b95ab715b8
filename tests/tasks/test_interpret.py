"""interpret with the knowledge base: paraphrases and synonyms map to the right task; misses say why."""
from __future__ import annotations

import pytest

from twinframe.core.errors import PipelineError
from twinframe.tasks.interpret import InterpretConfig, interpret
from twinframe.tasks.models.offline.knowledge import DEFAULT_KNOWLEDGE_DIR, KnowledgeBase, KnowledgeInterpreter


@pytest.fixture(scope="module")
def backend():
    return KnowledgeInterpreter(KnowledgeInterpreter.Settings())


@pytest.mark.parametrize("request_text, task_id", [
    ("please put a nail in the wall", "hammer_nail"),
    ("drive this nail into the board", "hammer_nail"),
    ("bang that tack into the fence", "hammer_nail"),
    ("set the cup down on the desk", "cup_place"),        # a cup without a handle has a twin of its own
    ("set the mug down on the desk", "mug_place"),
    ("put my coffee cup down on the counter", "mug_place"),
    ("pour water into the cup", "cup_fill"),
    ("pour some milk into the glass", "glass_fill"),
    ("put the soup bowl on the counter", "bowl_place"),
    ("fry the sausages in the frying pan", "pan_fry"),
    ("serve the omelette on the plate", "plate_serve"),
    ("scoop a spoonful of flour", "spoon_scoop"),
    ("ladle the broth into the bowl", "ladle_serve"),
    ("pour the water out of the pitcher into the mug", "pitcher_pour"),
    ("cut the bread on the plate", "knife_cut"),          # a plate named after the target is where, not what
    ("empty the mug into the sink", "mug_pour"),
    ("tighten this bolt", "screwdriver_screw"),
    ("drive the screw into the board", "screwdriver_screw"),
    ("slice the tomato", "knife_cut"),
    ("flip the burger", "spatula_flip"),
    ("season my salad", "salt_dispense"),
    ("bore a hole in the beam", "drill_hole"),
    ("measure a spoonful of salt", "spoon_scoop"),       # salt is what a shaker holds, not the shaker
    ("set the pizza slice on the dish", "plate_serve"),  # "dish out" is not every "dish"
    ("cut the apple in half", "knife_cut"),              # food is cut with a knife, string with scissors
])
def test_paraphrases_map_to_the_right_task(backend, request_text, task_id):
    spec = interpret(request_text, InterpretConfig(), backend)
    assert spec.task_id == task_id


def test_taskspec_carries_the_papers_prompts(backend):
    spec = interpret("please put a nail in the wall", InterpretConfig(), backend)
    assert (spec.tool, spec.target, spec.action, spec.feature_type) == ("hammer", "nail", "hammering", "plane")
    assert "striking face" in spec.image_prompt and "white background" in spec.image_prompt
    assert spec.detection_query == "Where is 'the hammer surface which touches the nail' in the image?"


def test_unmatched_request_names_the_closest_tasks_and_how_to_add_one(backend):
    with pytest.raises(PipelineError) as e:
        interpret("make me a sandwich", InterpretConfig(), backend)
    msg = str(e.value)
    assert "no task in the knowledge base matches" in msg and "closest:" in msg
    assert "configs/knowledge/" in msg


def test_ambiguous_request_is_an_error_naming_both(tmp_path):
    (tmp_path / "kb.yaml").write_text("""
tasks:
  - {id: a, tool: hammer, target: nail, action: x, feature: f, feature_key: striking_face, feature_type: plane,
     examples: [use the tool], image_prompt: p, detection_query: q}
  - {id: b, tool: mug, target: table, action: y, feature: g, feature_key: bottom, feature_type: plane,
     examples: [use the tool], image_prompt: p, detection_query: q}
""")
    b = KnowledgeInterpreter(KnowledgeInterpreter.Settings(path=tmp_path))
    with pytest.raises(PipelineError, match="ambiguous between"):
        b.interpret("use the tool")


def test_knowledge_base_covers_the_required_tasks():
    kb = KnowledgeBase.load(DEFAULT_KNOWLEDGE_DIR)
    assert len(kb.tasks) >= 8 and len({t.tool for t in kb.tasks}) >= 6


def test_editing_the_knowledge_base_changes_its_fingerprint(tmp_path):
    (tmp_path / "kb.yaml").write_text(
        "tasks:\n  - {id: a, tool: hammer, target: nail, action: x, feature: f, feature_key: k, "
        "feature_type: plane, examples: [hit it], image_prompt: p, detection_query: q}\n")
    s = KnowledgeInterpreter.Settings(path=tmp_path)
    before = KnowledgeInterpreter.fingerprint_settings(s)
    (tmp_path / "kb.yaml").write_text((tmp_path / "kb.yaml").read_text().replace("hit it", "strike it"))
    assert KnowledgeInterpreter.fingerprint_settings(s) != before


def test_every_tool_has_a_real_length_range_and_the_taskspec_carries_it(backend):
    """The knowledge base says how long real tools of each kind are (configs/knowledge/sizes.yaml), with a source,
    and interpret passes it on for the isolate stage's size prior."""
    kb = KnowledgeBase.load(DEFAULT_KNOWLEDGE_DIR)
    assert set(kb.tools) <= set(kb.sizes)
    assert all(s.source.strip() and 0 < s.length_m[0] < s.length_m[1] < 1.0 for s in kb.sizes.values())
    spec = interpret("flip the burger", InterpretConfig(), backend)
    assert spec.tool == "spatula" and spec.tool_length_m == kb.sizes["spatula"].length_m


def test_a_tool_without_a_size_gets_none_and_a_bad_or_conflicting_size_is_refused(tmp_path):
    from twinframe.core.errors import ConfigError

    task = """
tasks:
  - id: whisk_eggs
    tool: whisk
    target: bowl
    action: whisking
    feature: loop
    feature_key: loop
    feature_type: vertex
    examples: [whisk the eggs]
    image_prompt: a whisk
    detection_query: where is the whisk
"""
    (tmp_path / "kb.yaml").write_text(task)
    b = KnowledgeInterpreter(KnowledgeInterpreter.Settings(path=tmp_path))
    assert b.interpret("whisk the eggs").tool_length_m is None
    (tmp_path / "sizes.yaml").write_text("tool_sizes:\n  whisk: {length_m: [0.4, 0.2], source: shops}\n")
    with pytest.raises(ConfigError, match="shortest < longest"):
        KnowledgeBase.load(tmp_path)
    (tmp_path / "sizes.yaml").write_text("tool_sizes:\n  whisk: {length_m: [0.2, 0.35], source: shops}\n")
    assert KnowledgeInterpreter(KnowledgeInterpreter.Settings(path=tmp_path)).interpret("whisk the eggs").tool_length_m \
        == (0.2, 0.35)
    (tmp_path / "more.yaml").write_text("tool_sizes:\n  whisk: {length_m: [0.1, 0.35], source: other shops}\n")
    with pytest.raises(ConfigError, match="given twice"):
        KnowledgeBase.load(tmp_path)


def test_a_verb_of_another_task_does_not_lose_to_the_food_it_names(backend):
    """"stir the soup": soup lies on plates, but nothing is served; the plate's frame would be the wrong tool's."""
    try:
        spec = interpret("stir the soup", InterpretConfig(), backend)
    except PipelineError as e:                        # refused as ambiguous is fine; the plate is not
        assert "spoon_scoop" in str(e)
    else:
        assert spec.task_id == "spoon_scoop"


def test_a_phrase_that_loses_a_stopword_keeps_off_the_word_left():
    from twinframe.tasks.models.offline.knowledge import _build_concept_map

    m = _build_concept_map({"plate": ["plate", "dish"], "serving": ["serve", "dish up"], "taking": ["get some"]})
    assert m["dish"] == ["C_plate"]                   # "dish up" is not "dish"
    assert m["get"] == ["C_taking"]                   # ... but a word of no concept of its own keeps the phrase's
