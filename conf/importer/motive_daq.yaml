# format=motive_daq: a recording day, per block a Motive CSV + a LabVIEW/NI-DAQ log (docs/import.md).
# A day's session.yaml overrides rigid_body, follower_rigid_body and calibration.
rigid_body: null             # the handle's rigid body in the Motive export (null: the export's only one)
follower_rigid_body: null    # optional second rigid body (the follower's trunk) → follower_X, follower_Y, follower_heading
calibration: null            # the ATI .cal file, relative to the day folder (null: the folder's only *.cal)
scale: null                  # instead of a .cal: [Fx, Fy, Fz, Tx, Ty, Tz] in N/V and N·m/V (channels already axes)
daq_rate_hz: null            # the DAQ's rate; needed only for a log without time stamps or '# Sample rate:' line
max_marker_error_mm: null    # frames whose mean marker error exceeds this count as occluded
max_length_mismatch_s: 10.0  # a block's Motive and DAQ recordings may differ in length by at most this
