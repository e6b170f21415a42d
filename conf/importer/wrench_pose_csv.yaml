# format=wrench_pose_csv: a wrench CSV + a pose CSV, row k of both the same instant, no time column
# (src/hhi_ml/importers/wrench_pose_csv.py, docs/import.md). Defaults fit the KTH handover sample.
wrench_file: Wrench_interaction_saved.csv   # in the input folder (or input= names it); KTH also has Wrench_giver/taker_saved.csv
pose_file: baton_pose_saved.csv
rate_hz: 120             # the recording's rate (Hz); resampled to pipeline.sample_rate_hz
quaternion_order: auto   # for q0..q3: auto (the largest component on average is w) | xyzw | wxyz
up_axis: auto            # auto (of y and z, the one the position varies least along) | y | z
lag_s: 0.0               # the files are sample-synchronous
bias: none               # none (the files are already zeroed) | auto | [Fx, Fy, Fz, Tx, Ty, Tz]
block: 1
participant: null        # the import's participant= names it
