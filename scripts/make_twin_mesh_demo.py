"""Write configs/data/ball_peen_hammer.obj: a ball-peen hammer, a model none of the procedural families draws, for
the `twin.mesh` demo (configs/tasks/hammer_nail_user_twin.yaml). Built from trimesh primitives, in metres:
handle along +z, head along x, the flat striking face at +x (x = 0.062) and the ball peen at -x.

    python scripts/make_twin_mesh_demo.py
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

OUT = Path(__file__).resolve().parents[1] / "configs" / "data" / "ball_peen_hammer.obj"


def ball_peen_hammer() -> trimesh.Trimesh:
    handle = trimesh.creation.cylinder(radius=0.0125, height=0.32, sections=24)
    handle.apply_translation((0, 0, 0.16))
    grip = trimesh.creation.capsule(height=0.11, radius=0.0145, count=(16, 24))
    grip.apply_translation((0, 0, 0.075))
    neck = trimesh.creation.cylinder(radius=0.0115, height=0.105, sections=32,
                                     transform=trimesh.geometry.align_vectors((0, 0, 1), (1, 0, 0)))
    neck.apply_translation((0.004, 0, 0.315))
    eye = trimesh.creation.box((0.032, 0.026, 0.032))
    eye.apply_translation((0, 0, 0.315))
    face = trimesh.creation.cylinder(radius=0.0140, height=0.010, sections=40,
                                     transform=trimesh.geometry.align_vectors((0, 0, 1), (1, 0, 0)))
    face.apply_translation((0.057, 0, 0.315))
    peen = trimesh.creation.icosphere(subdivisions=3, radius=0.0135)
    peen.apply_translation((-0.052, 0, 0.315))
    return trimesh.util.concatenate([handle, grip, neck, eye, face, peen])


if __name__ == "__main__":
    mesh = ball_peen_hammer()
    mesh.vertices = np.round(mesh.vertices, 6)
    mesh.export(OUT)
    print(f"{OUT.name}: {len(mesh.vertices)} vertices, {len(mesh.faces)} faces, {OUT.stat().st_size / 1024:.0f} KB; "
          f"striking face at x = {mesh.vertices[:, 0].max():.4f} m")
