# The pliers_grip task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/pliers_grip_truth.json
# Made with: twinframe capture simulate --task pliers_grip --seed 7 --out configs/data/pliers_grip_capture.ply --json
flow: feature
task: "grip the wire with pliers"
real_object:
  point_cloud: ../data/pliers_grip_capture.ply
