# The mug_place task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/mug_place_truth.json
# Made with: twinframe capture simulate --task mug_place --seed 7 --out configs/data/mug_place_capture.ply --json
flow: feature
task: "set the cup down on the desk"
real_object:
  point_cloud: ../data/mug_place_capture.ply
