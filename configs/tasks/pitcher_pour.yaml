# The pitcher_pour task of the knowledge base on a simulated capture of a different variant than the twin.
# Ground truth of the capture's feature frame: ../data/pitcher_pour_truth.json
# Made with: twinframe capture simulate --task pitcher_pour --seed 7 --out configs/data/pitcher_pour_capture.ply --json
flow: feature
task: "pour water from the pitcher into the mug"
real_object:
  point_cloud: ../data/pitcher_pour_capture.ply
