# The salt_dispense task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/salt_dispense_truth.json
# Made with: twinframe capture simulate --task salt_dispense --seed 7 --out configs/data/salt_dispense_capture.ply --json
flow: feature
task: "sprinkle some salt on the plate"
real_object:
  point_cloud: ../data/salt_dispense_capture.ply
