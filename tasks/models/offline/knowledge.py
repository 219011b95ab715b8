"""Offline interpret backend: a task knowledge base (configs/knowledge/*.yaml) with paraphrase matching.

Matching: the request and every example phrasing are reduced to concept tokens (light stemming,
then the knowledge base's synonym lists map words and two-word phrases to concepts, so "cup" and
"mug", "desk" and "table" meet), then compared by TF-IDF cosine over concept unigrams and bigrams,
blended with a character n-gram TF-IDF that tolerates typos. The best task must clear a floor and
beat the runner-up by a margin; otherwise the request is unmatched or ambiguous and the error names
the closest tasks.

A match is also refused when the request names an object that no task uses as its tool (a bowl, a
glass, a wrench...) ahead of the matched task's own objects, without naming the matched tool: "put
the bowl on the table" is not the mug task, and a mug's frame on a bowl is worse than no frame.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from twinframe.core.artifacts import FeatureType, TaskSpec
from twinframe.core.errors import ConfigError, PipelineError, RefusalError
from twinframe.core.fingerprint import folder_fingerprint
from twinframe.core.resources import data_path

DEFAULT_KNOWLEDGE_DIR = data_path("knowledge")

_STOPWORDS = frozenset(
    "a an the this that these those my your our some any of in into on onto to for with from at by "
    "please can could would you me i it its is are be and or then now just up out over".split())
_SUFFIXES = ("ing", "ed", "es", "s")
_NAMED_TOOL_BONUS = 0.1
_NAMED_ACTION_BONUS = 0.1
_INSTRUMENT = re.compile(r"\b(?:with|using|use)\s+((?:[a-z]+\s*){1,4})")   # the words after "with ..."


class KnowledgeTask(BaseModel):
    """One task of the knowledge base, as written in configs/knowledge/*.yaml."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    id: str = Field(pattern=r"^[a-z0-9_]+$")
    tool: str
    target: str
    action: str
    feature: str
    feature_key: str
    feature_type: FeatureType
    examples: list[str] = Field(min_length=1)
    image_prompt: str
    detection_query: str


class ToolSize(BaseModel):
    """How large real tools of one kind are, as written under `tool_sizes:` in configs/knowledge/*.yaml.

    length_m: (shortest, longest) of the object's longest extent (the long side of its bounding box: a
    knife's overall length, a mug's height or its width with the handle, whichever is larger) over the makes
    people own; wide enough for every make, because a candidate outside it is taken for another kind of thing.
    source: where the numbers come from."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    length_m: tuple[float, float]
    source: str = Field(min_length=1)

    @model_validator(mode="after")
    def _ordered(self):
        lo, hi = self.length_m
        if not 0.0 < lo < hi:
            raise ValueError(f"length_m must be [shortest, longest] with 0 < shortest < longest, got {list(self.length_m)}")
        return self


class _KnowledgeFile(BaseModel):
    model_config = ConfigDict(extra="forbid")
    tasks: list[KnowledgeTask] = []
    tool_sizes: dict[str, ToolSize] = {}   # tool -> how large real ones are; a tool without one: not known
    synonyms: dict[str, list[str]] = {}
    objects: dict[str, list[str]] = {}     # things people handle that no task here has a twin of


@dataclass(frozen=True)
class Match:
    task: KnowledgeTask
    score: float
    phrase: str


class KnowledgeBase:
    """Tasks and synonyms loaded from every YAML file of one folder."""

    def __init__(self, tasks: list[KnowledgeTask], synonyms: dict[str, list[str]], fingerprint: str,
                 objects: dict[str, list[str]] | None = None, sizes: dict[str, ToolSize] | None = None):
        self.tasks = tasks
        self.sizes = dict(sizes or {})
        self.fingerprint = fingerprint
        objects = {k: v for k, v in (objects or {}).items() if k not in {t.tool for t in tasks}}
        merged = {k: list(v) for k, v in synonyms.items()}
        for k, v in objects.items():
            merged[k] = [*merged.get(k, []), *v]
        self._concepts = _build_concept_map(merged)
        self.tools = sorted({t.tool for t in tasks})
        # what a request may name as the thing it acts with: the tools of the tasks and the other
        # objects people handle (concept names)
        self.handled = set(self.tools) | set(objects)
        self._docs: list[tuple[KnowledgeTask, str, str]] = []
        for t in tasks:
            for ex in t.examples:
                self._docs.append((t, ex, self.concepts(ex)))
        from sklearn.feature_extraction.text import TfidfVectorizer  # slow import, only when used

        self._word = TfidfVectorizer(ngram_range=(1, 2), token_pattern=r"\S+", sublinear_tf=True)
        self._word_matrix = self._word.fit_transform([d[2] for d in self._docs])
        self._char = TfidfVectorizer(analyzer="char_wb", ngram_range=(3, 4), sublinear_tf=True)
        self._char_matrix = self._char.fit_transform([_normalise(d[1]) for d in self._docs])

    @classmethod
    def load(cls, folder: Path) -> "KnowledgeBase":
        files = sorted(Path(folder).glob("*.yaml"))
        if not files:
            raise ConfigError(f"knowledge base folder {folder} has no *.yaml files; point "
                              "backends.interpret.path at a folder like configs/knowledge")
        tasks: list[KnowledgeTask] = []
        synonyms: dict[str, list[str]] = {}
        objects: dict[str, list[str]] = {}
        sizes: dict[str, ToolSize] = {}
        for f in files:
            text = f.read_bytes()
            try:
                kf = _KnowledgeFile.model_validate(yaml.safe_load(text) or {})
            except (yaml.YAMLError, ValidationError) as e:
                raise ConfigError(f"knowledge base file {f.name} is not valid: {e}") from None
            tasks += kf.tasks
            for concept, words in kf.synonyms.items():
                synonyms.setdefault(concept, []).extend(words)
            for concept, words in kf.objects.items():
                objects.setdefault(concept, []).extend(words)
            for tool, size in kf.tool_sizes.items():
                if tool in sizes and sizes[tool].length_m != size.length_m:
                    raise ConfigError(f"knowledge base file {f.name}: tool_sizes.{tool} is given twice, as "
                                      f"{list(sizes[tool].length_m)} and {list(size.length_m)}; keep one")
                sizes[tool] = size
        ids = [t.id for t in tasks]
        dupes = sorted({i for i in ids if ids.count(i) > 1})
        if dupes:
            raise ConfigError(f"knowledge base {folder} defines task ids more than once: {', '.join(dupes)}")
        return cls(tasks, synonyms, folder_fingerprint(folder), objects, sizes)

    def concepts(self, text: str) -> str:
        """Text -> space-separated concept tokens (synonyms mapped, stopwords dropped)."""
        return " ".join(tok for _, toks in self.phrases(text) for tok in toks)

    def phrases(self, text: str) -> list[tuple[str, list[str]]]:
        """Text -> (phrase, its concept tokens) in reading order; a word no synonym list knows is its own token."""
        words = _content_words(text)
        out: list[tuple[str, list[str]]] = []
        i = 0
        while i < len(words):
            for n in (3, 2, 1):             # longest phrase first: "make a hole" before "hole"
                key = " ".join(words[i:i + n])
                if len(words) - i >= n and key in self._concepts:
                    out.append((key, self._concepts[key]))
                    i += n
                    break
            else:
                out.append((words[i], [words[i]]))
                i += 1
        return out

    def stranger(self, request: str, task: KnowledgeTask) -> str | None:
        """The object (a concept name) the request asks to act with that `task` has no part in, or None.

        Unless the request names the task's tool, an object people handle but no task uses as its tool
        is taken for what the request acts with when it follows "with" or "using" ("cut the paper with
        scissors") or comes before the task's target ("put the bowl on the table"); after the target it
        is a place ("cut the bread on the plate")."""
        def objects(text):
            return [{t[2:] for t in toks if t.startswith("C_")} | {p.replace(" ", "_")} for p, toks in self.phrases(text)]

        named = objects(request)
        if any(task.tool in cs for cs in named):
            return None
        for clause in _INSTRUMENT.findall(_normalise(request)):
            for cs in objects(clause):
                if (cs & self.handled) - {task.target}:
                    return sorted(cs & self.handled)[0]
        for cs in named:
            if task.target in cs:
                return None
            if cs & self.handled:
                return sorted(cs & self.handled)[0]
        return None


    def rank(self, request: str) -> list[Match]:
        """Every task with its best score over its examples, best first."""
        from sklearn.metrics.pairwise import cosine_similarity

        word = cosine_similarity(self._word.transform([self.concepts(request)]), self._word_matrix)[0]
        char = cosine_similarity(self._char.transform([_normalise(request)]), self._char_matrix)[0]
        sims = 0.75 * word + 0.25 * char
        # the object a request names is its strongest cue: a task done with a tool the request names
        # ("pour water into the cup") goes ahead of one whose examples merely read alike ("... my mug")
        named = {c for _, toks in self.phrases(request) for c in toks}
        sims = sims + np.array([_NAMED_TOOL_BONUS if "C_" + task.tool in named else 0.0 for task, _, _ in self._docs])
        # ... and the verb says what is done: "stir the soup" is the spoon's scooping, though soup lies on plates
        sims = sims + np.array([_NAMED_ACTION_BONUS if "C_" + task.action in named else 0.0 for task, _, _ in self._docs])
        best: dict[str, Match] = {}
        for (task, phrase, _), s in zip(self._docs, sims):
            if task.id not in best or s > best[task.id].score:
                best[task.id] = Match(task, float(s), phrase)
        return sorted(best.values(), key=lambda m: -m.score)


class KnowledgeInterpreter:
    """The `knowledge` backend of the interpret slot."""

    class Settings(BaseModel):
        model_config = ConfigDict(frozen=True, extra="forbid")
        kind: Literal["knowledge"] = "knowledge"
        path: Optional[Path] = None          # folder of *.yaml; None = the project's configs/knowledge
        min_score: float = Field(0.35, gt=0, le=1)
        min_margin: float = Field(0.04, ge=0, le=1)

    def __init__(self, settings: "KnowledgeInterpreter.Settings"):
        self.settings = settings
        self.kb = KnowledgeBase.load(settings.path or DEFAULT_KNOWLEDGE_DIR)

    @classmethod
    def fingerprint_settings(cls, settings: "KnowledgeInterpreter.Settings") -> str:
        """Part of the cache key, cheap to compute: editing the knowledge base re-runs interpret."""
        return folder_fingerprint(settings.path or DEFAULT_KNOWLEDGE_DIR)

    def interpret(self, request: str) -> TaskSpec:
        if not request.strip():
            raise ConfigError("task: the request is empty; say what to do, e.g. task: \"please put a nail in the wall\"")
        ranked = self.rank(request)
        top = ranked[0]
        closest = ", ".join(f"{m.task.id} ({m.score:.2f}, e.g. \"{m.phrase}\")" for m in ranked[:3])
        how = ("add an example phrasing or a new task to a file in configs/knowledge/ "
               "(see configs/knowledge/README.md), or choose a foundation-model interpret backend "
               "(backends.interpret: anthropic or openai) with a twin backend that draws any object")
        known = ", ".join(x.replace("_", " ") for x in self.kb.tools)
        if top.score < self.settings.min_score:
            raise PipelineError(f"interpret: no task in the knowledge base matches \"{request}\" "
                                f"(best score {top.score:.2f} < min_score {self.settings.min_score}); "
                                f"closest: {closest}; the tools it knows: {known}; {how}")
        odd = self.kb.stranger(request, top.task)
        if odd in self.kb.tools:             # the request acts with another known tool: its best task
            named = next(m for m in ranked if m.task.tool == odd)
            if named.score >= self.settings.min_score:
                top, odd = named, self.kb.stranger(request, named.task)
        t = top.task
        if odd is not None:
            odd = odd.replace("_", " ")
            tool = t.tool.replace("_", " ")
            raise RefusalError(
                f"interpret: \"{request}\" calls for a tool the knowledge base has no twin of ({odd!r}); the "
                f"closest task, {t.id}, is done with a {tool}, and a {tool}'s frame is wrong on anything else; "
                f"the tools it knows: {known}; to proceed, {how}; a task for a tool without a built-in twin family "
                f"takes your own mesh of one as its twin: `twin.mesh: PATH` with `twin.feature_points` on the "
                f"feature (README, \"Your own twin mesh\")",
                {"reason": "unknown_tool", "tool": odd, "known_tools": self.kb.tools, "closest_task": t.id})
        runner_up = next((m for m in ranked[1:] if _differs(m.task, top.task)), None)
        if runner_up and top.score - runner_up.score < self.settings.min_margin:
            raise PipelineError(f"interpret: \"{request}\" is ambiguous between {top.task.id} ({top.score:.2f}) "
                                f"and {runner_up.task.id} ({runner_up.score:.2f}); say which object or "
                                f"action you mean, or {how}")
        return TaskSpec(request=request, task_id=t.id, tool=t.tool, target=t.target, action=t.action,
                        feature=t.feature, feature_key=t.feature_key, feature_type=t.feature_type,
                        image_prompt=t.image_prompt, detection_query=t.detection_query,
                        tool_length_m=size.length_m if (size := self.kb.sizes.get(t.tool)) else None,
                        match_score=round(top.score, 4), matched_phrase=top.phrase, backend="knowledge")

    def rank(self, request: str) -> list[Match]:
        return self.kb.rank(request)


def _differs(a: KnowledgeTask, b: KnowledgeTask) -> bool:
    """Two tasks are a real ambiguity only if they would produce different features."""
    return (a.tool, a.feature_key) != (b.tool, b.feature_key)


def _normalise(text: str) -> str:
    return " ".join(re.findall(r"[a-z]+", text.lower()))


def _content_words(text: str) -> list[str]:
    return [_stem(w) for w in _normalise(text).split() if w not in _STOPWORDS]


def _stem(word: str) -> str:
    for suf in _SUFFIXES:
        if len(word) > len(suf) + 2 and word.endswith(suf):
            return word[: -len(suf)]
    return word


def _build_concept_map(synonyms: dict[str, list[str]]) -> dict[str, list[str]]:
    """word or two-word phrase (stemmed) -> the concepts it stands for (a word may serve several).

    A phrase that loses a stopword ("dish out", "plate up") would key on its other word alone and give every
    "dish" the concepts of serving; it counts only where that word is no synonym of its own."""
    out: dict[str, list[str]] = {}
    collapsed: list[tuple[str, str]] = []
    for concept, words in synonyms.items():
        token = "C_" + concept
        for w in [concept.replace("_", " "), *words]:
            content = _content_words(w)
            key = " ".join(content)
            if not key:
                continue
            if len(content) < len(_normalise(w).split()):
                collapsed.append((key, token))
            elif token not in out.setdefault(key, []):
                out[key].append(token)
    words = set(out)                                 # keys of whole phrases and single words
    for key, token in collapsed:
        if key not in words and token not in out.setdefault(key, []):
            out[key].append(token)
    return out


__all__ = ["KnowledgeInterpreter", "KnowledgeBase", "KnowledgeTask", "Match", "ToolSize", "DEFAULT_KNOWLEDGE_DIR"]
