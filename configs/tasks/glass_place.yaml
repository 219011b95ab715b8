# The glass_place task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/glass_place_truth.json
# Made with: twinframe capture simulate --task glass_place --seed 7 --out configs/data/glass_place_capture.ply --json
flow: feature
task: "put the glass on the table"
real_object:
  point_cloud: ../data/glass_place_capture.ply
