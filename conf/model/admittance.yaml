# A mass-damper from force to velocity: M dv/dt + D v = F (forward force), J dw/dt + D_th w = tau (yaw).
# Sensor axes: z forward, y up, so forward force is Fz and yaw torque Ty.
name: admittance
kind: admittance
history_ms: 1500         # covers ~3 time constants of the slowest response searched (2 s is truncated)
drives: {v: Fz, omega: Ty}
