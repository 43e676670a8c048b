# RL-SMC as a residual on the tuned fixed gains (issue 15 item 3; RL Zoo hyperparameter format, env_kwargs are
# this project's addition). θ = θ_tuned · exp(c·a): a = 0 is the tuned AISMC-NDO (agents/pretrained/tuned_gains.json),
# each episode starts there. The agent acts on the gains whose ±0.5 log-multiplier steps move the return most on
# validation episodes (k, C, k_psi, k2; the other six change it by < 0.3 of ~120), sees the extended observation
# (wave-frequency level, reference curvature/speed ahead, time since convergence) and is rewarded against the
# baseline twin (reward = tuned controller's cost − agent's cost on the same episode: 0 for a = 0).
# Default gain bounds (multipliers 0.5–2, bandwidth cap 1.34 × the default k/√C).
# The shipped RL-SMC (agents/pretrained/) is seed 0 of `train.py --config agents/configs/ppo_residual_tuned.yml
# --seeds 0-4`: 1 M steps, 6.5 min per seed on an idle core. Held-out results over the five seeds
# (python -m agents.seed_study, results/rl_seeds/): IAE 0.993× the tuned gains [0.987, 1.000], steady RMSE in sea
# states ≥ 3 0.767×, yaw chattering 0.733×, surge chattering 1.247×.
USVGainTuning-v0:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"
  env_kwargs:
    scenario: random
    base_controller: aismc-ndo
    action_period: 1.0
    mode: gains
    base_gains: tuned
    gain_names: [k, C, k_psi, k2]
    observation: extended
    reward_baseline: twin
    reward_gain_rate: 0.5
