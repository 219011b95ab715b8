# The cup_place task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/cup_place_truth.json
# Made with: twinframe capture simulate --task cup_place --seed 7 --out configs/data/cup_place_capture.ply --json
flow: feature
task: "put the cup on the table"
real_object:
  point_cloud: ../data/cup_place_capture.ply
