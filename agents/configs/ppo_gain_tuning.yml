# RL-SMC: PPO tuning the AISMC-NDO gains (RL Zoo hyperparameter format; env_kwargs are this project's addition).
# One decision per second of simulated time (20 control steps at dt = 0.05 s); 300 decisions per episode.
USVGainTuning-v0:
  n_envs: 8
  n_timesteps: !!float 2.5e6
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
  policy_kwargs: "dict(log_std_init=-0.5, net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"
  env_kwargs:
    scenario: random
    base_controller: aismc-ndo
    action_period: 1.0
    mode: gains
    reward_gain_rate: 0.5
