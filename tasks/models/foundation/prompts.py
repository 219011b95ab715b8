"""The prompts the foundation-model backends send, following the two papers (docs/design.md cites them).

Interpret (the feature paper, Demonstration): the LLM names the objects, the action and the feature type, and writes
the text-to-image prompt and the relation-based detection query ("Where is 'the hammer surface which touches
the nail' in the image?", Figure 4: queries about a part in its relation to the other object succeed where
queries about the part alone fail). Score: a second agent sees all four segmented candidates and scores
each with a reason. Quadrant (the pointing paper, Section 4.3.1): a minimal prompt that frames the workspace as a colour
wheel in four quadrants and constrains the answer to a closed label set.
"""
from __future__ import annotations

import json
from typing import Iterable, Optional

from twinframe.core.artifacts import TaskSpec
from twinframe.tasks.wheel import NOT_RECOGNIZED, QUADRANT_LABELS  # one closed label set for every backend

# The paper's worked example, given to the model as the one demonstration of the expected answer.
PAPER_EXAMPLE_REQUEST = "please put a nail in the wall"
PAPER_EXAMPLE_ANSWER = {
    "tool": "hammer",
    "target": "nail",
    "action": "hammering",
    "feature": "striking face",
    "feature_key": "striking_face",
    "feature_type": "plane",
    "image_prompt": (
        "Show only hammer and nail. The hammer and nail in position just before the hammer strikes the nail. "
        "The metal hammer head should be clearly visible, with the flat striking face oriented directly towards "
        "the camera. The striking face of the hammer head should be barely touching the top of the nail head, "
        "with no gap between them. Use a plain white background to isolate the hammer, nail, and striking face "
        "clearly."),
    "detection_query": "Where is 'the hammer surface which touches the nail' in the image?",
}

INTERPRET_SYSTEM = (
    "You turn a robot task request said in plain words into the semantic information a geometric feature "
    "detector needs. Identify the required objects (the tool the robot holds and the other object it acts on), "
    "the necessary action, and the task-relevant geometric feature of the tool with its type: a plane (a face "
    "that touches, presses or supports), an edge (a line that cuts or scrapes) or a vertex (a point or tip that "
    "pierces or drives). Then write two prompts. First, an image-generation prompt that shows only the two "
    "objects in position just before the action, with the feature clearly visible, barely touching the other "
    "object, oriented towards the camera, on a plain white background. Second, a detection query for a "
    "vision-language model that asks about the feature only through its relation to the other object, in the "
    "form \"Where is 'the <tool> <part> which touches the <other object>' in the image?\"; never ask about the "
    "part by its name alone. Reply with one JSON object and nothing else.")


def interpret_messages(request: str, vocabulary: Optional[dict[str, list[str]]] = None) -> tuple[str, list[dict]]:
    """(system, messages) for the interpret slot. `vocabulary` {heading: [names]} lists names the offline stages
    know (e.g. {"tool / target / feature_key": ["hammer / nail / striking_face"]}); the model is asked to reuse
    them when they fit."""
    keys = ", ".join(f'"{k}"' for k in PAPER_EXAMPLE_ANSWER)
    lines = [
        f"Task request: \"{request}\"",
        "",
        f"Answer with a JSON object with exactly these keys: {keys}. feature_type is one of \"plane\", "
        "\"edge\", \"vertex\"; feature_key is the feature in lower_snake_case.",
        "",
        f"Example. Request: \"{PAPER_EXAMPLE_REQUEST}\"",
        "Answer: " + json.dumps(PAPER_EXAMPLE_ANSWER),
    ]
    if vocabulary:
        lines += ["", "These are known tasks; when the request is one of them, or its objects or feature are among "
                      "these, use the names exactly as written:"]
        lines += [f"  {k}: {', '.join(sorted(set(v)))}" for k, v in vocabulary.items() if v]
    return INTERPRET_SYSTEM, [{"role": "user", "content": "\n".join(lines)}]


def detect_text(spec: TaskSpec, answer_format: str) -> str:
    """The detection query of the TaskSpec (relation-based, the feature paper, Figure 4) plus how to give the box."""
    return f"{spec.detection_query.strip()} {answer_format}".strip()


JSON_BOX_FORMAT = (
    "Reply with one JSON object and nothing else: {\"found\": true or false, \"box\": [x0, y0, x1, y1], "
    "\"confidence\": a number from 0 to 1, \"reason\": one short sentence}. The box is the tight bounding box of "
    "that region, with coordinates normalised to 0-1000 across the image's width (x) and height (y), "
    "(0, 0) the top-left corner. If the region is not visible, give found false and box null.")

GROUNDING_BOX_FORMAT = "Answer with the bounding box of that region in the format [[x0,y0,x1,y1]]."

SCORE_SYSTEM = (
    "You are the second agent of a geometric feature detector. You check the segmentation results of a "
    "vision-language model on four generated images and score each one, so that the best can be chosen. "
    "Reply with one JSON object and nothing else.")


def score_text(spec: TaskSpec, views: Iterable[int]) -> str:
    """The instruction shown before the four candidate images (each labelled "Candidate <view>")."""
    views = list(views)
    return (
        f"Task: {spec.action} - the {spec.tool} acts on the {spec.target}. The feature to find is the "
        f"{spec.feature} of the {spec.tool} (a {spec.feature_type}): {spec.detection_query.strip()} "
        f"Each candidate image shows the segmented region highlighted in blue, inside a red box. Score every "
        f"candidate from 0 to 10 for how well the highlighted region covers exactly the {spec.feature} of the "
        f"{spec.tool} that would touch the {spec.target} (all of it, and nothing else: not the {spec.target}, "
        f"not another part, not the background), and give one short reason each. Candidates: "
        f"{', '.join(str(v) for v in views)}. Answer with a JSON object: "
        "{\"candidates\": [{\"view\": <candidate number>, \"score\": <0-10>, \"reason\": \"...\"}, ...]} "
        "with one entry for every candidate.")


QUADRANT_SYSTEM = (
    "You help a robot arm point at a colour. The image shows the robot's workspace: a colour wheel divided into "
    "four quadrants (upper left, upper right, lower left, lower right, as seen in the image). You answer with "
    "the quadrant only.")


def quadrant_text(request: str) -> str:
    labels = ", ".join(QUADRANT_LABELS)
    return (
        f"User request: \"{request}\"\n"
        f"Which quadrant of the colour wheel holds the colour the user asks for? Answer with exactly one of these "
        f"labels: {labels}. If the image shows no colour wheel or the colour is not on it, answer "
        f"{NOT_RECOGNIZED}. Reply with the label only, e.g. lower_left.\n"
        "Examples of the form of an answer: \"point to the blue-green colour\" -> lower_left; "
        "\"show me where orange is\" -> upper_right.")


def reask_feedback(problem: str) -> str:
    """What the model is told when its reply does not fit (the error fed back)."""
    return (f"Your reply could not be used: {problem}. Answer again, following the requested format exactly, "
            "with nothing before or after it.")


__all__ = ["QUADRANT_LABELS", "NOT_RECOGNIZED", "PAPER_EXAMPLE_ANSWER", "PAPER_EXAMPLE_REQUEST", "INTERPRET_SYSTEM",
           "interpret_messages", "detect_text", "JSON_BOX_FORMAT", "GROUNDING_BOX_FORMAT", "SCORE_SYSTEM",
           "score_text", "QUADRANT_SYSTEM", "quadrant_text", "reask_feedback"]
