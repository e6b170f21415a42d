# The study's robot (V-REP "dr12": 5 kg, 0.12 m long, 0.16 m wheel to wheel) and controller.
track: 0.16              # m, wheel to wheel
wheel_radius: 0.03       # m (not given by the study; a robot this size)
wheel_speed_max: 100.0   # rad/s: 3 m/s straight, and 2 m/s with 9 rad/s unsaturated
wheel_accel_max: null    # rad/s^2; null = kinematic labels, as in the study
controller: kanayama     # or fierro_lewis (the thesis's eq. 16)
gains: {k1: 2.0, k2: 2.0, k3: 1.0}
smoothing_s: 0.15        # Savitzky-Golay window for differentiating the handle path
window:
  lo: 2.5                # m: the study's learning window
  hi: 6.0
  by: axis               # axis = distance along the walking axis; arc = arc length s
