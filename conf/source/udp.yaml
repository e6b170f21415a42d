# One JSON object per datagram: {"t": s, "Fx": N, …, "Tz": N·m} (optionally "seq", "status").
kind: udp
address: 127.0.0.1:9860        # where serve listens
rate_hz: 100                   # the sender's sample rate
rate_tolerance: 0.05           # refuse to serve when samples arrive (kernel stamps, first 1 s) off rate_hz by more than this
range: [1000, 1000, 1000, 100, 100, 100]   # |value| beyond this is a fault (the sender's sensor range)
