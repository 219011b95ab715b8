# The mug_fill task on a tabletop scene (the mug on a table beside two objects of other kinds), as a cloud.
# Ground truth: ../data/mug_fill_scene_truth.json. Made with:
#   twinframe capture simulate --task mug_fill --scene --seed 7 --out configs/data/mug_fill_scene.pcd \
#     --depth-out configs/data/mug_fill_scene_depth.png --json > configs/data/mug_fill_scene_truth.json
# (the depth image form: real_object.depth: ../data/mug_fill_scene_depth.png with its _intrinsics.json)
flow: feature
task: "fill the mug with water"
real_object:
  point_cloud: ../data/mug_fill_scene.pcd
