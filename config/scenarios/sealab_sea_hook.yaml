# sealab_cruise (the three-wing craft at 25 m/s in the JONSWAP sea of a 10 kn wind) on the
# SEALAB paper's sea-hook damper, commanded from the state estimate (the UKF): the hull hooked
# to mean sea level (beta 0), gain 40 kN s/m, the damper's 1-20 kN s/m range. The graph's
# counterpart of bench/bench_control.py's sealab_cruise_10kn sea_hook row. Compare with the
# passive run: sealab report runs/sealab_sea_hook/run.mcap
#   --baseline runs/sealab_cruise/run.mcap
name: sealab_sea_hook
description: three-wing craft at 25 m/s, 10 kn wind sea, sea-hook damper (40 kN s/m) from the estimate
vessel: sealab_three_wing
sea: {type: jonswap_wind, wind_speed_kn: 10.0, heading_deg: 180}
control: {law: sea_hook, gain: 40000.0}
duration: 60.0
seed: 3
ramp_time: 5.0
imus: [hull_imu, skid_front_imu, skid_rear_imu]
