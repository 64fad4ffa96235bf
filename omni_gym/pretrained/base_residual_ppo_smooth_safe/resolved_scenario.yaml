payload_mass:
- 5.0
- 15.0
payload_location: base
payload_offset:
- 0.1
- 0.05
- 0.0
floor_friction:
- 0.5
- 0.8
wheel_friction:
- 0.05
- 0.15
wheel_viscous_friction:
- 0.0
- 0.005
motor_strength:
- 0.8
- 1.0
action_delay:
- 1
- 2
encoder_counts: 400
obs_noise_std: 0.002
