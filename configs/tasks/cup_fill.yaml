# The cup_fill task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/cup_fill_truth.json
# Made with: twinframe capture simulate --task cup_fill --seed 7 --out configs/data/cup_fill_capture.ply --json
flow: feature
task: "fill the cup with water"
real_object:
  point_cloud: ../data/cup_fill_capture.ply
