"""Run configs: YAML validated into frozen pydantic models before any stage runs.

Every problem is reported at once with its YAML path, unknown names get a "did you mean", `--set`
overrides apply before validation, and relative paths resolve against the config file's folder.
"""
from __future__ import annotations

import difflib
import warnings
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    create_model,
    field_validator,
    model_validator,
)

from twinframe.core.errors import ConfigError

FROZEN = ConfigDict(frozen=True, extra="forbid")


class StoreConfig(BaseModel):
    model_config = FROZEN
    root: Optional[Path] = None        # None: $TWINFRAME_STORE, else ./artifacts


class PrefectConfig(BaseModel):
    """How flows reach Prefect. `server` (default): a local Prefect server that twinframe starts once
    in the background and reuses (runs are kept and shown in its UI); `ephemeral`: Prefect's own
    temporary server per process (slow to start, and it may drop task-run records at exit). With
    PREFECT_API_URL set in the environment, that server is used whatever the mode."""

    model_config = FROZEN
    mode: Literal["server", "ephemeral"] = "server"
    port: int = Field(4200, ge=1024, le=65535)


class CameraIntrinsics(BaseModel):
    """A pinhole depth camera: focal lengths and principal point in pixels, the image size in pixels."""

    model_config = FROZEN
    fx: float = Field(..., gt=0.0)
    fy: float = Field(..., gt=0.0)
    cx: float
    cy: float
    width: int = Field(..., ge=1)
    height: int = Field(..., ge=1)


class PickPoint(BaseModel):
    model_config = FROZEN
    point: tuple[float, float, float]          # metres, in the cloud's coordinates: the object nearest to it


class PickBox(BaseModel):
    model_config = FROZEN
    box: tuple[int, int, int, int]             # u0, v0, u1, v1 pixels of the depth/colour image

    @field_validator("box")
    @classmethod
    def _ordered(cls, v):
        if not (v[2] > v[0] and v[3] > v[1]):
            raise ValueError(f"expected u0 < u1 and v0 < v1 (pixels), got {list(v)}")
        return v


class RealObject(BaseModel):
    model_config = FROZEN
    point_cloud: Optional[Path] = None
    units: Literal["m", "mm"] = "m"                   # of the cloud file's coordinates; mm is scaled to metres on reading
    sensor_pose: Optional[list[list[float]]] = None   # (4, 4) camera2world in metres; None: cloud is in the sensor frame
    # A depth camera's frame instead of a cloud (tasks/depth_image.py); see docs/design.md, Inputs.
    depth: Optional[Path] = None                       # 16-bit PNG, depth_scale units per metre, 0 = no return
    color: Optional[Path] = None                       # optional colour image of the same size
    intrinsics: Optional[Union[CameraIntrinsics, Path]] = None   # inline, or an Open3D PinholeCameraIntrinsic JSON
    depth_scale: float = Field(1000.0, gt=0.0)
    depth_trunc_m: float = Field(3.0, gt=0.0)          # returns farther than this are dropped
    # Which object of a scene is the task's (tasks/isolate.py): auto = the best match to the twin.
    pick: Union[Literal["auto", "largest", "nearest"], PickPoint, PickBox] = "auto"

    @model_validator(mode="after")
    def _one_capture(self):
        if (self.point_cloud is None) == (self.depth is None):
            got = "both" if self.depth is not None else "neither"
            raise ValueError(f"give exactly one of real_object.point_cloud (a PLY, PCD, XYZ or NPY file) and "
                             f"real_object.depth (a 16-bit depth PNG), got {got}")
        if self.depth is not None and self.intrinsics is None:
            raise ValueError("real_object.intrinsics is missing: a depth image needs the camera's fx, fy, cx, cy, "
                             "width, height (inline) or the JSON file Open3D's PinholeCameraIntrinsic writes")
        if self.color is not None and self.depth is None:
            raise ValueError("real_object.color is given without real_object.depth; a colour image goes with "
                             "the depth image it is registered to")
        if isinstance(self.pick, PickBox) and self.intrinsics is None:
            raise ValueError("real_object.pick: box needs real_object.intrinsics (the pixels of which image?); "
                             "give the intrinsics, or pick by point [x, y, z]")
        return self

    @field_validator("sensor_pose")
    @classmethod
    def _is_rigid(cls, v):
        if v is None:
            return v
        from twinframe.core.geometry import require_rigid  # numpy: loaded only when a pose is given
        return require_rigid(v)


class TwinMesh(BaseModel):
    """`twin:` of a feature run config: a user's own twin mesh in place of the tool's built-in family.

    The file is read when the run starts and stored as the twin stage's input artifact, so its bytes (not its
    path) are part of the stage's cache key: editing the file re-runs twin and what follows, moving it does not."""

    model_config = FROZEN
    mesh: Path                                          # PLY, OBJ, STL, GLB/GLTF or OFF; a GLB scene is concatenated
    mesh_units: Literal["m", "cm", "mm"] = "m"          # of the mesh file's coordinates (and of feature_points)
    # Points on the task feature, in the mesh file's coordinates and units: a list of [x, y, z], or a JSON,
    # YAML, XYZ, NPY or PLY file of them. The faces near them become the feature (tasks/models/offline/user_twin.py).
    feature_points: Optional[Union[list[tuple[float, float, float]], Path]] = None

    @field_validator("feature_points")
    @classmethod
    def _some_points(cls, v):
        if isinstance(v, list) and not v:
            raise ValueError("the list is empty: give a few [x, y, z] points on the feature, or leave the field out")
        return v


def arm_config_model():
    """`arm:` of a run config: the arm model file plus how to reach the arm (twinframe.hardware.dispatch)."""
    from twinframe.hardware.dispatch import DispatchConfig

    class ArmConfig(DispatchConfig):
        model: Optional[Path] = None       # arm model YAML; None = configs/arms/dofbot.yaml
    return ArmConfig


def backend_field(classes: dict[str, type]) -> tuple[Any, Any]:
    """The pydantic field of one backend slot: a discriminated union of its backends' Settings,
    where a bare string is the backend's name with its default settings."""
    settings = [c.Settings for c in classes.values()]
    union = settings[0] if len(settings) == 1 else Annotated[Union[tuple(settings)], Field(discriminator="kind")]
    default_cls = settings[0]
    default_kind = next(iter(classes))

    def _normalise(v):
        if isinstance(v, str):
            return {"kind": v}
        if isinstance(v, dict) and "kind" not in v:      # settings of the default backend, kind left out
            return {"kind": default_kind, **v}
        return v
    typ = Annotated[union, BeforeValidator(_normalise)]
    return (typ, Field(default_factory=default_cls))


def build_run_model(flow: str, stages, slots: dict[str, dict[str, type]], extra_fields: dict) -> type[BaseModel]:
    """The config model of one flow, made from its DAG's stage configs and backend slots."""
    stage_fields = {s.name: (s.config, Field(default_factory=s.config)) for s in stages if s.config}
    with warnings.catch_warnings():      # the stage "register" shadows ABC.register, harmlessly
        warnings.filterwarnings("ignore", message='Field name "register"')
        stages_model = create_model(f"{flow.title()}Stages", __config__=FROZEN, **stage_fields)
    backend_fields = {slot: backend_field(classes) for slot, classes in slots.items()}
    backends_model = create_model(f"{flow.title()}Backends", __config__=FROZEN, **backend_fields)
    return create_model(
        f"{flow.title()}RunConfig", __config__=FROZEN,
        flow=(Literal[flow], ...),
        task=(str, Field(..., min_length=1)),
        name=(Optional[str], None),
        stages=(stages_model, Field(default_factory=stages_model)),
        backends=(backends_model, Field(default_factory=backends_model)),
        store=(StoreConfig, Field(default_factory=StoreConfig)),
        prefect=(PrefectConfig, Field(default_factory=PrefectConfig)),
        **extra_fields,
    )


# A run config has a few hundred YAML nodes; these bound what a hostile or broken file can cost before any
# validation (an alias bomb, `&a [*a, *a, ...]` nested a few levels, is small on disk and huge once expanded).
MAX_CONFIG_BYTES = 4 * 2**20
MAX_YAML_NODES = 100_000            # nodes after every alias is expanded, as the loaded dicts and lists hold them
MAX_YAML_DEPTH = 64


def read_yaml(path: Path) -> dict:
    try:
        size = Path(path).stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise ConfigError(f"config file {path} is {size / 2**20:.1f} MiB, larger than the "
                              f"{MAX_CONFIG_BYTES // 2**20} MiB a run config may be; give the YAML run config "
                              "(configs/ holds examples), not a data file")
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist; check the path (configs/ holds examples)") from None
    except IsADirectoryError:
        raise ConfigError(f"config file {path} is a folder; give the YAML file itself "
                          "(configs/ holds examples)") from None
    except OSError as e:
        raise ConfigError(f"config file {path} cannot be read: {e.strerror}") from None
    try:
        text = raw.decode("utf-8-sig")
        if "\x00" in text:
            raise UnicodeDecodeError("utf-8", raw, raw.index(b"\x00"), raw.index(b"\x00") + 1, "NUL byte")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not a text YAML file (byte 0x{raw[e.start]:02x} at offset {e.start} is not "
                          "UTF-8 text); give a UTF-8 YAML run config (configs/ holds examples)") from None
    data = load_yaml_text(text, str(path))
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a run config is a YAML mapping with at least `flow:` and `task:`, "
                          f"got {type(data).__name__}")
    return data


def load_yaml_text(text: str, source: str):
    """yaml.safe_load, refusing before construction a document that expands (aliases included) to more
    than MAX_YAML_NODES nodes or nests deeper than MAX_YAML_DEPTH, or whose aliases refer to themselves."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_expanded_size(node, source)
        return loader.construct_document(node)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(f"{source}: not valid YAML{where}: {getattr(e, 'problem', None) or e}") from None
    except RecursionError:
        raise ConfigError(f"{source}: the YAML nests deeper than {MAX_YAML_DEPTH} levels; a run config nests "
                          "a few levels (stages.register.voxel_size_m)") from None
    finally:
        loader.dispose()


def _check_expanded_size(root: yaml.Node, source: str) -> None:
    """Count the nodes of the tree that `root` expands to, each shared (aliased) node once per use."""
    sizes: dict[int, int] = {}
    open_nodes: set[int] = set()

    def size(node: yaml.Node, depth: int) -> int:
        if id(node) in sizes:
            return sizes[id(node)]
        if depth > MAX_YAML_DEPTH:
            raise ConfigError(f"{source}: the YAML nests deeper than {MAX_YAML_DEPTH} levels; a run config "
                              "nests a few levels (stages.register.voxel_size_m)")
        if id(node) in open_nodes:
            raise ConfigError(f"{source}: a YAML alias refers to a node that contains it (a recursive "
                              "structure); a run config is a plain tree, remove the alias")
        open_nodes.add(id(node))
        if isinstance(node, yaml.SequenceNode):
            children = list(node.value)
        elif isinstance(node, yaml.MappingNode):
            children = [n for pair in node.value for n in pair]
        else:
            children = []
        total = 1
        for child in children:
            total += size(child, depth + 1)
            if total > MAX_YAML_NODES:
                raise ConfigError(f"{source}: the YAML expands to more than {MAX_YAML_NODES} values once its "
                                  "aliases (*name) are replaced by what their anchors (&name) hold; a run config "
                                  "has a few hundred, so remove the repeated aliases")
        open_nodes.discard(id(node))
        sizes[id(node)] = total
        return total

    size(root, 0)


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """`a.b=value` (value parsed as YAML) into a copy of the config dict."""
    out = _deep_copy(data)
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected key.path=value, e.g. --set stages.twin.seed=3")
        try:
            value = load_yaml_text(raw, f"--set {key.strip()}") if raw.strip() else ""
        except ConfigError as e:
            if "not valid YAML" not in str(e):
                raise
            value = raw
        node = out
        parts = key.strip().split(".")
        for p in parts[:-1]:
            nxt = node.get(p)
            if isinstance(nxt, str):
                nxt = {"kind": nxt}             # `backends.detect: foo` then `--set backends.detect.model=x`
            if not isinstance(nxt, dict):
                nxt = {}
            node[p] = nxt
            node = nxt
        node[parts[-1]] = value
    return out


def validate(model: type[BaseModel], data: dict, source: str, base_dir: Path) -> BaseModel:
    try:
        cfg = model.model_validate(data)
    except ValidationError as e:
        lines = [_describe(err, model) for err in e.errors()]
        raise ConfigError(f"{source}: {len(lines)} problem{'s' if len(lines) > 1 else ''} in the config:\n  "
                          + "\n  ".join(lines)) from None
    return resolve_paths(cfg, base_dir)


def resolve_paths(model: BaseModel, base_dir: Path) -> BaseModel:
    """Relative Path fields anywhere in the model -> absolute, against the config file's folder."""
    updates = {}
    for name in type(model).model_fields:
        value = getattr(model, name)
        if isinstance(value, Path) and not value.is_absolute():
            updates[name] = (base_dir / value).resolve()
        elif isinstance(value, BaseModel):
            new = resolve_paths(value, base_dir)
            if new is not value:
                updates[name] = new
    return model.model_copy(update=updates) if updates else model


def _describe(err: dict, model: type[BaseModel]) -> str:
    loc = ".".join(str(p) for p in err["loc"] if not _is_union_tag(p))
    msg = err["msg"]
    if err["type"] == "extra_forbidden":
        parent = _model_at(model, err["loc"][:-1])
        if parent is not None:
            hint = difflib.get_close_matches(str(err["loc"][-1]), list(parent.model_fields), n=1)
            allowed = ", ".join(parent.model_fields)
            msg = f"unknown field{'; did you mean ' + repr(hint[0]) + '?' if hint else ''} (allowed: {allowed})"
    elif err["type"] == "union_tag_invalid":
        ctx = err.get("ctx", {})
        tags = [t.strip(" '") for t in str(ctx.get("expected_tags", "")).split(",")]
        hint = difflib.get_close_matches(str(ctx.get("tag", "")), tags, n=1)
        msg = f"unknown backend {ctx.get('tag')!r}{'; did you mean ' + repr(hint[0]) + '?' if hint else ''} (known: {', '.join(tags)})"
    elif err["type"] == "literal_error":
        ctx = err.get("ctx", {})
        expected = [t.strip(" '") for t in str(ctx.get("expected", "")).replace(" or ", ",").split(",")]
        hint = difflib.get_close_matches(str(err.get("input")), expected, n=1)
        msg = f"{msg}, got {err.get('input')!r}" + (f"; did you mean {hint[0]!r}?" if hint else "")
    elif "input" in err and err["type"] not in ("missing",) and not isinstance(err["input"], (dict, list)):
        msg = f"{msg}, got {err['input']!r}"
    return f"{loc or '(top level)'}: {msg}"


def _is_union_tag(p) -> bool:
    return isinstance(p, str) and p in _UNION_TAGS


_UNION_TAGS: set[str] = set()


def register_union_tags(tags) -> None:
    """Backend kinds appear in pydantic error paths as union tags; they are not YAML keys."""
    _UNION_TAGS.update(tags)


def _model_at(model: type[BaseModel], loc) -> Optional[type[BaseModel]]:
    cur: Any = model
    for p in loc:
        if _is_union_tag(p):
            continue
        fields = getattr(cur, "model_fields", None)
        if not fields or p not in fields:
            return None
        cur = _unwrap_model(fields[p].annotation)
    return cur if hasattr(cur, "model_fields") else None


def _unwrap_model(annotation):
    import typing
    if hasattr(annotation, "model_fields"):
        return annotation
    for arg in typing.get_args(annotation):
        m = _unwrap_model(arg)
        if m is not None:
            return m
    return None


def _deep_copy(d):
    """A copy of the dicts and lists of loaded YAML. Not copy.deepcopy: that keeps a YAML alias (`*name`) one
    shared object, so `--set` on one place it is used would change every place."""
    if isinstance(d, dict):
        return {k: _deep_copy(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_deep_copy(v) for v in d]
    return d
