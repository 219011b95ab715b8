"""The real object's capture from `real_object:` of a run config: a point cloud file or a depth camera's frame,
what is known of the camera, and how to choose the object in a scene."""
from __future__ import annotations

import warnings

from twinframe.core.artifacts import PointCloud
from twinframe.core.errors import InputNotice
from twinframe.flows.pipelines.config import CameraIntrinsics, PickBox, PickPoint, RealObject
from twinframe.tasks.isolate import CameraInfo, Pick


def read_capture(ro: RealObject) -> tuple[PointCloud, CameraInfo]:
    """(cloud, camera): the capture as a PointCloud (metres, camera frame unless sensor_pose) and its camera."""
    from twinframe.tasks import depth_image

    intr = None
    if isinstance(ro.intrinsics, CameraIntrinsics):
        intr = depth_image.intrinsics_from_mapping(ro.intrinsics.model_dump())
    elif ro.intrinsics is not None:
        intr = depth_image.read_intrinsics(ro.intrinsics)
    as_tuple = None if intr is None else (intr.fx, intr.fy, intr.cx, intr.cy, intr.width, intr.height)
    if ro.depth is not None:
        cloud = depth_image.load_depth_image(ro.depth, intr, color_path=ro.color, depth_scale=ro.depth_scale,
                                             depth_trunc_m=ro.depth_trunc_m)
        return cloud, CameraInfo(source="depth_image", intrinsics=as_tuple)
    from twinframe.tasks.cloud_io import load_point_cloud
    cloud, dropped = load_point_cloud(ro.point_cloud, ro.units)
    if dropped:
        warnings.warn(InputNotice(f"{ro.point_cloud.name}: dropped {dropped} of {dropped + len(cloud.points)} points "
                                  "with NaN or infinite coordinates"))
    return cloud, CameraInfo(source="point_cloud", intrinsics=as_tuple)


def pick_of(ro: RealObject) -> Pick:
    """The isolate stage's Pick from `real_object.pick`."""
    if isinstance(ro.pick, PickPoint):
        return Pick("point", point=tuple(float(v) for v in ro.pick.point))
    if isinstance(ro.pick, PickBox):
        return Pick("box", box=tuple(int(v) for v in ro.pick.box))
    return Pick(ro.pick)
