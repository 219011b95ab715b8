# The hammer_nail task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/hammer_nail_truth.json
# Made with: twinframe capture simulate --task hammer_nail --seed 7 --out configs/data/hammer_nail_capture.ply --json
flow: feature
task: "please put a nail in the wall"
real_object:
  point_cloud: ../data/hammer_nail_capture.ply
