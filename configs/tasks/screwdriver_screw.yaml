# The screwdriver_screw task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/screwdriver_screw_truth.json
# Made with: twinframe capture simulate --task screwdriver_screw --seed 7 --out configs/data/screwdriver_screw_capture.ply --json
flow: feature
task: "tighten the screw"
real_object:
  point_cloud: ../data/screwdriver_screw_capture.ply
