# The plate_serve task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/plate_serve_truth.json
# Made with: twinframe capture simulate --task plate_serve --seed 7 --out configs/data/plate_serve_capture.ply --json
flow: feature
task: "put the food on the plate"
real_object:
  point_cloud: ../data/plate_serve_capture.ply
