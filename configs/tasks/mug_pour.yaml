# The mug_pour task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/mug_pour_truth.json
# Made with: twinframe capture simulate --task mug_pour --seed 7 --out configs/data/mug_pour_capture.ply --json
flow: feature
task: "pour the coffee from the mug into the bowl"
real_object:
  point_cloud: ../data/mug_pour_capture.ply
