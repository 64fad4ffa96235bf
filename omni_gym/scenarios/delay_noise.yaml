description: >
  Sensing and actuation: actions act 1-2 control steps (10-20 ms) late, the encoders count 400 per
  motor revolution (the paper's figure) and every measured state entry carries 2 mm / 2 mrad noise.
action_delay: [1, 2]
encoder_counts: 400
obs_noise_std: 0.002
