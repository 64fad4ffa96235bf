description: >
  An unmodelled payload, drawn per episode. On the vehicle a 5-15 kg load on the chassis top, its
  centre of mass off-centre; on the whole-body task a 0.3-1.0 kg object held at the tool tip.
payload_mass: [5.0, 15.0]
payload_location: base
payload_offset: [0.10, 0.05, 0.0]
overrides:
  omni_gym/YoubotWholeBodyTracking-v0:
    payload_mass: [0.3, 1.0]
    payload_location: ee
    payload_offset: [0.0, 0.0, 0.0]
