# The hammer demo on a tabletop scene: the hammer lies on a table beside two objects of other kinds, seen by a
# depth camera from above the table. The isolate stage removes the table, splits the rest into objects and
# keeps the one that matches the twin. Made with:
#   twinframe capture simulate --task hammer_nail --scene --seed 7 --out configs/data/hammer_nail_scene.pcd \
#     --depth-out configs/data/hammer_nail_scene_depth.png --json > configs/data/hammer_nail_scene_truth.json
# (the same scene as a cloud: real_object.point_cloud: data/hammer_nail_scene.pcd)
flow: feature
task: "please put a nail in the wall"
real_object:
  depth: data/hammer_nail_scene_depth.png            # 16-bit PNG, millimetres (depth_scale 1000), 0 = no return
  intrinsics: data/hammer_nail_scene_depth_intrinsics.json
