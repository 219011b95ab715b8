# The drill_hole task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/drill_hole_truth.json
# Made with: twinframe capture simulate --task drill_hole --seed 7 --out configs/data/drill_hole_capture.ply --json
flow: feature
task: "drill a hole in the board"
real_object:
  point_cloud: ../data/drill_hole_capture.ply
