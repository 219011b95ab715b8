# The spatula_flip task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/spatula_flip_truth.json
# Made with: twinframe capture simulate --task spatula_flip --seed 7 --out configs/data/spatula_flip_capture.ply --json
flow: feature
task: "flip the pancake"
real_object:
  point_cloud: ../data/spatula_flip_capture.ply
