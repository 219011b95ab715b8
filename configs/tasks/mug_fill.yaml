# The mug_fill task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/mug_fill_truth.json
# Made with: twinframe capture simulate --task mug_fill --seed 7 --out configs/data/mug_fill_capture.ply --json
flow: feature
task: "fill the mug with water"
real_object:
  point_cloud: ../data/mug_fill_capture.ply
