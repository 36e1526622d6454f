# The Fridsma cabin of fridsma_regular_head (regular head waves, Fr 1.2, H/b 0.222, lambda/L 4)
# on a semi-active skyhook damper commanded from the state estimate: the graph's counterpart of
# bench/bench_control.py's skyhook_continuous row (c_sky 60 N s/m, the damper's c_max).
# Compare with the passive run: sealab report runs/fridsma_skyhook/run.mcap
#   --baseline runs/fridsma_regular_head/run.mcap
name: fridsma_skyhook
description: Fridsma cabin in regular head waves at Fr 1.2, skyhook (c_sky 60 N s/m) from the estimate
vessel: fridsma_cabin
sea: {type: regular, height: 0.0666, wavelength: 6.0, heading_deg: 180}
control: {law: skyhook_continuous, c_sky: 60.0}
duration: 30.0
ramp_time: 3.0
imus: [cabin_imu, hull_imu]
