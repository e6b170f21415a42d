# The admittance follower of the closed loop (src/hhi_ml/playback/followers.py): M, D, J, D_theta
# fitted by admittance.model on the training trials; playback and loop-train compose the same keys
deadband_n: 1.0        # N on the forward force (a published mobile-base node used 6.5 N for its heavier base)
deadband_nm: 0.02      # N*m on the yaw torque
lowpass_hz: 2.0        # first-order low-pass on the wrench
