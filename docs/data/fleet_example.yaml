# A fleet of the paper's gearbox for fleet_node (-p fleet_file:=...) and gear-dynamics live --fleet.
# Format: gear_dynamics_ros/fleet.py and docs/fleet.md. Times are simulated seconds since the stream starts.
fleet:
  set: {xi: 0.12}                 # every gearbox: a little more damping than the preset
  seed: 0                         # gearbox i's accelerometer noise seed: seed + 100 (i - 1)
  gearboxes:
    - {input_speed: 2900.0}       # gearbox_01: healthy, a little slower
    - {speed_profile: [[0.0, 2800.0], [5.0, 3200.0]]}   # gearbox_02: a run-up over 5 s, then held
  generate:
    - {healthy: 3}                                       # gearbox_03 ... 05
    - {faulty: 2, fault_gear: planet, fault_planet: 2, severities: [0.3, 0.6]}   # gearbox_06, 07
    - {degrading: 1, fault_gear: sun, law: exponential, from: 0.05, to: 0.6, over_s: 30.0}   # gearbox_08
