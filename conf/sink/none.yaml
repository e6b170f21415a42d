# No command datagrams (a simulated robot only: backend=kinematic|mujoco, or a dry run).
address: null
