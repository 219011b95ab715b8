# The hammer_nail task with your own twin: a mesh of any similar hammer (a catalogue model, a scan) in place of
# the built-in hammer family. Here a ball-peen hammer (scripts/make_twin_mesh_demo.py wrote it) twins the claw
# hammer of the capture; the marked points on its flat striking face make the feature.
# Ground truth of the capture's feature frame: ../data/hammer_nail_truth.json
flow: feature
task: "please put a nail in the wall"
twin:
  mesh: ../data/ball_peen_hammer.obj      # PLY, OBJ, STL or GLB; relative to this file
  mesh_units: m                           # of the file's coordinates and of feature_points (m, cm or mm)
  feature_points:                         # a few points on the striking face, in the mesh's coordinates
    - [0.062, 0.0, 0.315]
    - [0.062, 0.008, 0.315]
    - [0.062, 0.0, 0.305]
real_object:
  point_cloud: ../data/hammer_nail_capture.ply
