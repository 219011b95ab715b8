# The wrench_tighten task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/wrench_tighten_truth.json
# Made with: twinframe capture simulate --task wrench_tighten --seed 7 --out configs/data/wrench_tighten_capture.ply --json
flow: feature
task: "tighten the nut with a wrench"
real_object:
  point_cloud: ../data/wrench_tighten_capture.ply
