# The exact unicycle of the labels: no inertia, no slip (src/hhi_ml/robot/backends/kinematic.py).
name: kinematic
