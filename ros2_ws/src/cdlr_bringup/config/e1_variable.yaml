# Experiment E1 (sagittal flexion-extension, FSMVA paper) with variable
# admittance, lockstep simulated time. The main job: the realistic robot (every hardware effect)
# with the published 10 N stand-in on the 10 kg point mass; `--preset ideal` the ideal hardware;
# `--preset realistic` the prosthetic limb hanging from its hip: the controller pretensions the
# cables before E1, the supervisor arms once they are up (docs/safety.md, the limb; run
# --duration 16.1 for the start and a whole E1).
# Run: ros2 run cdlr_bringup graph e1_variable.yaml   (or bash scripts/run_session.sh)
# A standard ROS 2 parameter file (the node sections) plus the launcher's `graph:`.
graph:
  duration: 14.6                       # one flexion-extension cycle (s, simulated)
  preset: paper                        # true robot + patient (docs/fidelity.md): ideal | paper | realistic
  record: ''                           # bag directory to record to ('' = none)

/**:
  ros__parameters:
    robot_config: ''                   # '' = packaged cdlr_model/data/robot.yaml
    control_rate: 1000.0               # Hz, driver step = controller rate
    initial_position: [0.25, 0.84, 0.37992]   # E1 start: ankle below the hip (m)

cdlr_driver:
  ros__parameters:
    clock_mode: sim
    lockstep: true
    lockstep_wait_timeout: 2.0         # wall s to wait for a command/heartbeat before braking
    seed: 1
    hardware_seed: 1                   # the draw of the true robot's calibration errors etc.
    sensor_noise: true

# The controller and the supervisor act on the sample stamps, not on /clock: no use_sim_time
# (it would cost each of them a /clock callback per step; docs/realtime.md).
cdlr_fsmva:
  ros__parameters:
    lockstep: true
    trajectory: e1
    admittance.mode: variable          # none | small | medium | large | variable
    admittance_preset: paper           # paper (the tables at face value, SI) | recommended

cdlr_safety_supervisor:
  ros__parameters:
    lockstep: true                     # evaluate every sample (deterministic runs)
    sensor_timeout: 2.0                # wall s: lockstep time can pause on a loaded machine

cdlr_viz:                              # 3D markers on /cdlr/markers (docs/visualization.md)
  ros__parameters:
    use_sim_time: true                 # 30 Hz of simulated time; marker stamps follow the driver's /clock
