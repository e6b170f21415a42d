# How a played-back or closed-loop run is measured (src/hhi_ml/playback/measures.py); playback and
# loop-train compose the same keys
arc_points: 200        # stations of arc fraction for curvature and heading
smooth_m: 0.5          # m: Gaussian σ along the path (removes the gait's sway, keeps the turns)
trim_m: 0.3            # m left out at both ends (starting and stopping)
segment_m: 1.0         # m of the human path per heading-change segment
straight_deg: 10.0     # a segment turning less than this is straight
dtw_window_s: 1.0      # Sakoe-Chiba band of the speed DTW
oscillation_hz: 0.5    # turn-rate power above this counts as oscillation
max_lag_s: 1.5         # longest follower lag searched
