# Serve a decoder live: a force sensor in, bounded robot commands out (docs/serve.md).
#   hhi-ml serve model=<run id | runs:/… | models:/… | dir>   (or participant=P01 alias=production)
#                source=netft|udp|replay|lsl source.address=HOST:PORT sink.address=HOST:PORT
#                control.address=HOST:PORT duration_s=S
# Review conf/envelope/ (the limits, the watchdog, the guard) and conf/source/ (the sensor's
# range, rate, channels) before pointing it at a robot.
defaults:
  - paths: default
  - dataset: sim
  - tracking: default
  - robot: dr12            # the base: track, wheel radius, wheel-speed limit (the shaper's)
  - shaper: default        # the command shaper shared with playback
  - source: netft
  - sink: udp
  - envelope: walking
  - backend: null          # also drive a simulated robot: backend=kinematic | backend=mujoco
  - hydra: default
  - _self_

model_uri: null            # `hhi-ml serve model=…` sets this
participant: null          # without model=: serve models:/decoder-<participant>@<alias>
alias: production
duration_s: null           # s to serve; null: until {"cmd": "shutdown"} or Ctrl-C
rest_commands: 5           # zero twists (state stopped) sent on every exit — the end, an error, a signal — one a
                           # command period apart, before the sockets close: a lossy link may drop some
deadline_ms: null          # a command later than this after its sample's receipt is a missed deadline (null: one decoder period)
realtime:
  # The loop's thread under SCHED_FIFO at this priority (Linux; needs root, CAP_SYS_NICE or an rtprio
  # limit — without it the loop serves at normal priority and the summary says so). At 1 kHz on a
  # busy machine this is what keeps the latency's tail under 2 ms. null: normal scheduling.
  priority: 50
control:
  address: 127.0.0.1:9871  # UDP, JSON: stop, resume, switch, status, shutdown (anyone who reaches it can stop and move the robot)
filter:                    # input faster than the decoder's rate: causal Butterworth low-pass, then decimation
  order: 4
  cutoff_hz: null          # null: a quarter of the decoder's rate (25 Hz at 100 Hz); delays the wrench 17 ms (order 2: 9 ms)
switch:
  ramp_ms: 500             # hand-over from one participant's decoder to the next
status: auto               # the live terminal line: auto (stderr is a terminal) | true | false
record:
  enabled: true
  dir: ${paths.experiments_dir}/serve/${now:%Y-%m-%d_%H-%M-%S}
  inputs: true             # every raw input sample (at the sensor's rate)
  rosbag: false            # also a ROS 2 bag: WrenchStamped on /wrench, TwistStamped on /cmd_vel
  flush_s: 2.0             # chunks on disk at least this often (a crash loses at most this much)
hydra:
  job:
    name: serve
