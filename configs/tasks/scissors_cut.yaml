# The scissors_cut task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/scissors_cut_truth.json
# Made with: twinframe capture simulate --task scissors_cut --seed 7 --out configs/data/scissors_cut_capture.ply --json
flow: feature
task: "cut the string with scissors"
real_object:
  point_cloud: ../data/scissors_cut_capture.ply
