# The spoon_scoop task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/spoon_scoop_truth.json
# Made with: twinframe capture simulate --task spoon_scoop --seed 7 --out configs/data/spoon_scoop_capture.ply --json
flow: feature
task: "scoop the sugar out of the bowl with a spoon"
real_object:
  point_cloud: ../data/spoon_scoop_capture.ply
