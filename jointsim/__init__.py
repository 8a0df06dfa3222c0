"""jointsim: co-simulation of joint-torque-controlled robots (command-line entry point)."""
