"""RL-SMC: reinforcement-learning gain tuning on top of the analytic sliding-mode controllers."""
