# The pointing paper's pointing task: which quadrant of the colour wheel holds the colour asked for, then the
# arm points at that quadrant's centroid. A dry run until execute is true (or --execute); try it
# against the simulated arm: `twinframe arm simulate --tcp 127.0.0.1:6104` in another terminal.
flow: pointing
task: "point to the orange colour"
capture:
  image: data/wheel_sample.jpg          # or camera: 0, or server: HOST:6103
arm:
  link: socket://127.0.0.1:6104         # the robot's command server; a device path for serial
  protocol: seed-tcp                    # seed-tcp ($20...# text frames) or yahboom-serial (FF FC frames)
  execute: false
