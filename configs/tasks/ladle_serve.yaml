# The ladle_serve task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/ladle_serve_truth.json
# Made with: twinframe capture simulate --task ladle_serve --seed 7 --out configs/data/ladle_serve_capture.ply --json
flow: feature
task: "ladle the soup into the bowls"
real_object:
  point_cloud: ../data/ladle_serve_capture.ply
