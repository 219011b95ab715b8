# The knife_cut task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/knife_cut_truth.json
# Made with: twinframe capture simulate --task knife_cut --seed 7 --out configs/data/knife_cut_capture.ply --json
flow: feature
task: "cut the bread"
real_object:
  point_cloud: ../data/knife_cut_capture.ply
