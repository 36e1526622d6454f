# Example parameters of vessel_plant (ros2 run sealab_ros vessel_plant --ros-args --params-file ...)
vessel_plant:
  ros__parameters:
    scenario: default          # a name in config/scenarios or a path
    time_mode: lockstep        # lockstep | sim | real ('' = the scenario's)
    real_time_factor: 1.0      # sim mode only
    command_timeout: 2.0       # s (wall) a lockstep period waits for its damper command
    wave_timeout: 5.0          # s (wall) a period waits for its wave block
    duration: 0.0              # s; 0 = the scenario's
    subscriber_timeout: 30.0   # s (wall) bound of the wait for the loop before t = 0
    loop_imus: ['scenario']    # IMU mounts that must have a reader first ('scenario': its imus)
    loop_readers: ['']         # 'node:topic' pairs that must have subscribed first (the graph
                               # lists its estimator's and controller's inputs)
