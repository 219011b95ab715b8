"""Requests in plain words, worded as users type them: does the offline interpreter pick the right tool?

Two lists of phrasings, each a task of one of the categories the real-object benchmark covers. DEV was
written to test the knowledge base and its misses were then mended (so it now measures little); HELD_OUT
was written after that and never tuned on: none of its phrasings may be copied into configs/knowledge/,
and a change made to fix one of its misses moves that phrasing to DEV. The interpreter must answer with
the expected tool and a feature of the expected type, or refuse (unmatched or ambiguous: exit 1 in a run).
Another tool is the worst answer: its twin's frame would be put on the object in front of the robot.
Prints every miss and one RESULT line (the held-out figures first).

    .venv/bin/python benchmarks/requests.py
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from twinframe.core.errors import TwinframeError  # noqa: E402
from twinframe.tasks.models.offline.knowledge import KnowledgeInterpreter  # noqa: E402

# (tool, feature type) -> requests; a glass is the cup category's own twin, so either answers a cup.
DEV: dict[tuple[tuple[str, ...], str], list[str]] = {
    (("hammer",), "plane"): [
        "drive this nail into the board", "hit the nail with a hammer", "nail the picture hook to the wall",
        "tap the tent peg into the ground", "hammer in the nail", "pound the nail flush with the surface",
        "I need to nail two planks together"],
    (("mug",), "plane"): [
        "pour coffee into my mug", "fill the mug up with tea", "can you pour milk in the mug", "top up my mug",
        "put some hot chocolate in the mug", "put the mug on the table", "place my mug on the desk",
        "set the mug down", "put down the coffee mug on the coaster"],
    (("cup", "glass"), "plane"): [
        "pour juice into the cup", "fill up the glass with water", "pour me a cup of water", "fill the paper cup",
        "put the cup on the tray", "place the glass on the table", "set down the cup"],
    (("screwdriver",), "vertex"): [
        "tighten the screw", "loosen the screws on the panel", "drive the screw into the wall plug",
        "screw the hinge back on", "use a screwdriver on this screw"],
    (("knife",), "edge"): [
        "cut the bread", "slice an onion", "chop the carrots", "carve the roast chicken", "cut the apple in half",
        "dice the potato"],
    (("spatula",), "plane"): [
        "flip the pancake", "turn over the fried egg", "lift the cookies off the baking tray"],
    (("power_drill",), "vertex"): [
        "drill a hole in the wall", "make a hole in the wood", "drill into the concrete", "bore through the plank"],
    (("bowl",), "plane"): [
        "put the bowl on the table", "place the soup bowl on the counter", "set the cereal bowl down"],
    (("spoon",), "plane"): [
        "stir the soup", "scoop up some sugar", "take a spoon of yoghurt", "eat the cereal with a spoon",
        "measure a spoonful of salt"],
    (("frying_pan",), "plane"): [
        "fry an egg", "cook the steak in the pan", "saute the onions", "make an omelette in the frying pan"],
    (("plate",), "plane"): [
        "put the food on the plate", "serve dinner on the plate", "put the cookies on a plate",
        "set the pizza slice on the dish"],
}

HELD_OUT: dict[tuple[tuple[str, ...], str], list[str]] = {
    (("hammer",), "plane"): [
        "knock in that nail sticking out of the floorboard", "fix the loose nail in the fence",
        "put a nail in so I can hang the mirror", "drive a tack into the corkboard", "nail down the carpet edge"],
    (("mug",), "plane"): [
        "make me a mug of coffee", "pour the hot water into my mug", "put my tea mug on the bedside table",
        "leave the mug next to the sink", "fill the cocoa mug halfway"],
    (("cup", "glass"), "plane"): [
        "pour some lemonade into the glass", "fill the cup to the brim", "put the empty cup on the shelf",
        "get me a glass of water", "place the tumbler on the coaster"],
    (("screwdriver",), "vertex"): [
        "undo the screws on the battery cover", "tighten the screw on my glasses", "take out the screws from the plate",
        "screw the handle onto the drawer", "turn this screw clockwise"],
    (("knife",), "edge"): [
        "cut the cheese into cubes", "slice the cucumber thinly", "chop the onion for the sauce",
        "cut a slice of the cake", "trim the fat off the steak"],
    (("spatula",), "plane"): [
        "flip the burgers on the grill", "turn the omelette", "lift the fried egg onto the plate",
        "flip the crepe over"],
    (("power_drill",), "vertex"): [
        "drill a hole for the shelf bracket", "make holes in the plank for the screws", "bore a hole in the door",
        "drill through the plywood"],
    (("bowl",), "plane"): [
        "put the mixing bowl on the counter", "set the bowl of fruit on the table", "place the empty bowl in the rack"],
    (("spoon",), "plane"): [
        "scoop the ice cream with a spoon", "stir my tea", "take a spoonful of honey", "spoon the sauce over the pasta"],
    (("frying_pan",), "plane"): [
        "fry some mushrooms", "cook the pancakes in the skillet", "heat the oil in the frying pan",
        "brown the mince in the pan"],
    (("plate",), "plane"): [
        "serve the pasta on a plate", "put the toast on the plate", "lay the steak on the dinner plate",
        "put the biscuits on a plate"],
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.parse_args()
    backend = KnowledgeInterpreter(KnowledgeInterpreter.Settings())
    t0 = time.perf_counter()
    held, dev = judge(backend, HELD_OUT, "held out"), judge(backend, DEV, "dev")
    n = sum(held.values()) + sum(dev.values())
    ms = 1000 * (time.perf_counter() - t0) / max(n, 1)
    h = sum(held.values())
    print(f"RESULT requests right={held['right'] / h:.4f} wrong_tool={held['wrong'] / h:.4f} "
          f"refused={held['refused'] / h:.4f} cases={h} dev_right={dev['right'] / max(sum(dev.values()), 1):.4f} "
          f"dev_wrong_tool={dev['wrong'] / max(sum(dev.values()), 1):.4f} ms_per_request={ms:.1f}")
    return 0


def judge(backend, lists: dict, name: str) -> dict[str, int]:
    counts = {"right": 0, "wrong": 0, "refused": 0}
    for (tools, feature_type), requests in lists.items():
        for request in requests:
            try:
                spec = backend.interpret(request)
            except TwinframeError as e:
                counts["refused"] += 1
                print(f"  {name}: refused {request!r}: {str(e).splitlines()[0][:110]}")
                continue
            right = spec.tool.replace(" ", "_") in tools and spec.feature_type == feature_type
            counts["right" if right else "wrong"] += 1
            if not right:
                print(f"  {name}: WRONG {request!r} -> {spec.tool} / {spec.feature} ({spec.feature_type}); "
                      f"expected {' or '.join(tools)}")
    print(f"{name}: {sum(counts.values())} requests, {counts['right']} right, {counts['wrong']} another tool, "
          f"{counts['refused']} refused")
    return counts


if __name__ == "__main__":
    sys.exit(main())
