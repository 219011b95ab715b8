"""interpret: a request in plain words -> TaskSpec (objects, action, feature type, the two prompts)."""
from __future__ import annotations

from pydantic import BaseModel, ConfigDict

from twinframe.core.artifacts import TaskSpec
from twinframe.tasks.models.base import InterpretBackend


class InterpretConfig(BaseModel):
    """The interpret stage has no settings of its own: what it does is the backend's choice."""

    model_config = ConfigDict(frozen=True, extra="forbid")


def interpret(request: str, cfg: InterpretConfig, backend: InterpretBackend) -> TaskSpec:
    return backend.interpret(request.strip())
