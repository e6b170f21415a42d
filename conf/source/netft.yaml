# An ATI Net F/T (or any device speaking its RDT protocol). It streams to ONE client at a time.
kind: netft
address: 192.168.1.1:49152     # the sensor's factory IP; RDT is UDP port 49152
rate_hz: 1000                  # the RDT output rate set on the sensor (web page: Communications)
rate_tolerance: 0.05           # refuse to serve when records arrive (kernel stamps, first 1 s) off rate_hz by more than this fraction
calibration: config            # config (the counts below) | tcp (READCALINFO on calibration_port) | xml (http_port/netftapi2.xml)
counts_per_force: 1000000      # counts per N (the Net F/T's default with N units)
counts_per_torque: 1000000     # counts per N·m
force_units: N                 # the units the counts above are per; calibration=config asks the sensor (READCALINFO) …
torque_units: N-m              # … and refuses a mismatch (a box set to lbf would read 4.45× too strong)
units_trusted: false           # true: do not ask (a device without the Net F/T's TCP port); the units above are taken as stated
calibration_port: null         # TCP READCALINFO port; null: the RDT port − 1 (49151 beside 49152, as on a Net F/T)
http_port: 80
channels: [Fx, Fy, Fz, Tx, Ty, Tz]   # the training frame's channel of each RDT channel, '-' to negate
range: [580, 580, 1160, 20, 20, 20]  # |Fx| |Fy| |Fz| N, |Tx| |Ty| |Tz| N·m: your transducer's calibrated range (here a Mini45 SI-580-20)
start_attempts: 5              # start requests before giving up …
retry_ms: 100                  # … this far apart
bias_on_start: false           # send the RDT software-bias command (tare) before streaming
