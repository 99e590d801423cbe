# Delay compensation, live (issue #21's preset): the paper's car with the whole command
# delayed by 20 ms (delay model `force`) and the controller's state predictor (held road),
# on the body-mode and wheel-hop bands. Against the same run without it:
#   scripts/rig.sh --config <this file> --compensation none
# `/**` applies to all nodes; each node's section adds its own parameters.
/**:
  ros__parameters:
    # vehicle (paper Table 1/2); c1 = 2 zeta1 m1 w1, c = 2 zeta m2 w2
    m1: 36.0
    m2: 240.0
    k1: 160000.0
    k2: 16000.0
    zeta1: 0.03
    zeta_min: 0.001
    zeta_max: 0.15
    period_s: 0.001
road:
  ros__parameters:
    profile: stepped_sine
    sample_period_s: 0.001
    preview_s: 0.5
    stepped_sine:
      # the body-mode (1.24 Hz) and wheel-hop (11.1 Hz) bands of docs/analysis.md's grid
      freqs_hz: [1.0, 1.1, 1.15, 1.2, 1.25, 1.3, 1.4, 1.5, 1.6, 9.0, 9.5, 10.0, 10.5, 11.0, 11.5, 12.0, 12.5, 13.0]
      dwell_s: [20.0]             # the longest dwell: each ends once the analysis has measured it
      end_when_measured: true
      measured_lead_s: 1.0
      amplitude_m: 0.01
plant:
  ros__parameters:
    mode: lockstep
    clock_every_n: 10             # /clock every 10 ms of sim time: the road and the recorder need no more
    substeps: 2
    damper_mode: force            # with the controller's command: the `force` delay model
    passive_zeta: 0.15
    fallback_zeta: 0.15
    command_timeout_s: 5.0       # lockstep: only a controller that has gone should trigger the fail-safe, not a loaded machine
controller:
  ros__parameters:
    use_sim_time: true
    law: skyhook_on_off
    tau_s: 0.02
    delay_applies_to: command
    compensation: predictor       # its plant model (damper mode, substeps) is set from the plant's by the launcher
    compensation_road: held
    initial_command: c_min
analysis:
  ros__parameters:
    use_sim_time: true
    window_s: 3.0                 # measured window at the end of each dwell (whole cycles)
    settle_tolerance: 0.001       # cycle-to-cycle body amplitude change that counts as steady
    settle_cycles: 3
    spectrum_window_s: 10.0       # window at the end of each dwell whose spectrum classifies the response
    not_settling_after_s: 15.0    # a dwell still not steady this long after its start is measured as not settling
    control_rate_divisors: [2, 4, 10]   # the report re-runs the loop offline at h/2, h/4, h/10
