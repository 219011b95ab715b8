# The pan_fry task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/pan_fry_truth.json
# Made with: twinframe capture simulate --task pan_fry --seed 7 --out configs/data/pan_fry_capture.ply --json
flow: feature
task: "fry an egg in the pan"
real_object:
  point_cloud: ../data/pan_fry_capture.ply
