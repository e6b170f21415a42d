# The closed loop (src/hhi_ml/playback/closed_loop.py): the references beside a follower, when a
# trial is completed or lost; playback and loop-train compose the same keys
references: [human, admittance]   # the simulated human follower behind the same leader; a classical admittance
settle_s: 1.0          # s the leader stands at the end before the trial counts as completed
max_stretch_m: 0.8     # m of arm stretch beyond which the leader lets go (an arm's length; the cohort's humans stay below 0.6 m)
