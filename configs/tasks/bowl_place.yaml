# The bowl_place task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/bowl_place_truth.json
# Made with: twinframe capture simulate --task bowl_place --seed 7 --out configs/data/bowl_place_capture.ply --json
flow: feature
task: "put the bowl on the table"
real_object:
  point_cloud: ../data/bowl_place_capture.ply
