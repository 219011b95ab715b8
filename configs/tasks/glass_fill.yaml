# The glass_fill task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/glass_fill_truth.json
# Made with: twinframe capture simulate --task glass_fill --seed 7 --out configs/data/glass_fill_capture.ply --json
flow: feature
task: "fill the glass with water"
real_object:
  point_cloud: ../data/glass_fill_capture.ply
