# A Lab Streaming Layer stream (pylsl), found by name or type.
kind: lsl
name: null
type: Wrench
channels: [Fx, Fy, Fz, Tx, Ty, Tz]   # used when the stream's channel labels are not our names
rate_hz: null                  # null: the stream's nominal rate
rate_tolerance: 0.05           # refuse to serve when samples arrive (first 1 s) off the rate by more than this fraction
resolve_timeout_s: 5.0
range: [1000, 1000, 1000, 100, 100, 100]
