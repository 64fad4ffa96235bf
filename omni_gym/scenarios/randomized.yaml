description: >
  For training, not evaluation: every mismatch drawn per episode from a range that reaches down to the
  nominal value (no payload, the nominal floor, no gearbox friction, full motor strength, no delay), so
  one policy sees the nominal robot, each single mismatch and all of them together. Sensing is always
  on: 400 encoder counts per revolution and 2 mm / 2 mrad noise.
payload_mass: [0.0, 15.0]
payload_location: base
payload_offset: [0.10, 0.05, 0.0]
floor_friction: [0.5, 1.0]
wheel_friction: [0.0, 0.15]
wheel_viscous_friction: [0.0, 0.005]
motor_strength: [0.8, 1.0]
action_delay: [0, 2]
encoder_counts: 400
obs_noise_std: 0.002
overrides:
  omni_gym/YoubotWholeBodyTracking-v0:
    payload_mass: [0.0, 1.0]
    payload_location: ee
    payload_offset: [0.0, 0.0, 0.0]
