# PX4's multicopter cascade at its default gains (MC_*, MPC_*), the rate gains on normalised
# torque scaled by this vehicle's τ_max; attitude and rate stages are the SITL autopilot's own.
# Override a PX4 gain under `gains:`, e.g. gains: {yaw_p: 2.8, rate_p: [0.15, 0.15, 0.2]}.
kind: pid
rate_feedforward: true      # the reference's body rates go to the rate loop as feed-forward
