# The bowl_fill task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/bowl_fill_truth.json
# Made with: twinframe capture simulate --task bowl_fill --seed 7 --out configs/data/bowl_fill_capture.ply --json
flow: feature
task: "fill the bowl with water"
real_object:
  point_cloud: ../data/bowl_fill_capture.ply
