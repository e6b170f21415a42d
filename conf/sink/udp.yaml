# Commands as one JSON object per datagram: {"seq", "t", "v", "omega", "state", "participant"}.
address: 127.0.0.1:9870        # the robot's command bridge
