"""twin: TaskSpec -> four digital-twin images of the tool in its task context (the feature paper, Figure 2 step 2)."""
from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from twinframe.core.artifacts import TaskSpec, TwinSet
from twinframe.core.errors import ConfigError
from twinframe.tasks.mesh_io import UserTwinMesh
from twinframe.tasks.models.base import TwinBackend


class TwinConfig(BaseModel):
    """How the twins are made: image size, the seed, how much the objects vary, cameras and light.

    The variation fields change the objects' proportions and scale per seed; the camera fields spread the four
    viewpoints around the view that shows the task feature best, as the text-to-image prompt asks.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")
    image_size_px: int = Field(512, ge=64, le=2048)
    n_views: int = 4
    seed: int = Field(0, ge=0)
    variation: float = Field(0.15, ge=0.0, lt=0.6)        # relative spread of the object's proportions
    scale_range: tuple[float, float] = (0.9, 1.1)         # overall size factor of the tool, uniform
    target_variation_frac: float = Field(0.5, ge=0.0, le=1.0)   # the target varies this fraction of `variation`
    fov_deg: float = Field(40.0, gt=5.0, lt=120.0)        # horizontal and vertical field of view
    azimuth_spread_deg: float = Field(120.0, ge=0.0, le=270.0)  # from the first to the fourth view
    azimuth_jitter_deg: float = Field(10.0, ge=0.0, le=45.0)
    elevation_jitter_deg: float = Field(6.0, ge=0.0, le=30.0)
    camera_distance_jitter: float = Field(0.08, ge=0.0, lt=0.5)   # relative, uniform
    light_direction_camera: tuple[float, float, float] = (-0.25, -0.35, -1.0)  # towards the key light, camera axes
    fill_light: float = Field(0.35, ge=0.0, le=1.0)       # a second light mirrored across the optical axis
    ambient: float = Field(0.3, ge=0.0, le=1.0)
    contact_gap_m: float = Field(0.0005, ge=0.0, le=0.05)  # gap left between the tool's feature and the target
    # A user's twin mesh (twin.mesh): how its marked feature points become the feature region.
    max_point_offset_m: float = Field(0.005, gt=0.0)      # a marked point farther from the surface is refused
    feature_radius_m: float = Field(0.003, gt=0.0)        # faces this near a marked point are the feature's
    flat_angle_deg: float = Field(10.0, gt=0.0, lt=90.0)  # a plane grows over neighbours within this angle

    @field_validator("n_views")
    @classmethod
    def _four_views(cls, v: int) -> int:
        if v != 4:
            raise ValueError(f"the twin stage makes four views, as the feature paper does; got {v}")
        return v

    @model_validator(mode="after")
    def _ranges(self) -> "TwinConfig":
        lo, hi = self.scale_range
        if not 0 < lo <= hi:
            raise ValueError(f"scale_range must be 0 < low <= high, got {self.scale_range}")
        if sum(c * c for c in self.light_direction_camera) == 0:
            raise ValueError("light_direction_camera must not be the zero vector")
        return self


def make_twins(spec: TaskSpec, cfg: TwinConfig, backend: TwinBackend, user: UserTwinMesh | None = None) -> TwinSet:
    """The four twin views for the task; of the user's twin mesh in place of the tool's family when given."""
    if user is None:
        return backend.make_twins(spec, cfg)
    if not getattr(backend, "renders_user_mesh", False):
        raise ConfigError(f"twin.mesh: the {getattr(backend.settings, 'kind', type(backend).__name__)} twin backend "
                          "draws its own images; a twin mesh is posed and rendered by the procedural backend "
                          "(backends.twin: procedural), or leave twin.mesh out")
    return backend.make_twins(spec, cfg, user=user)
