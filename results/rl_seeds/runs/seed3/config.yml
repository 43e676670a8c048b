USVGainTuning-v0:
  n_envs: 8
  n_timesteps: 1000000
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True}'
  policy_kwargs: dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]),
    activation_fn=nn.Tanh)
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  env_kwargs:
    scenario: random
    base_controller: aismc-ndo
    action_period: 1.0
    mode: gains
    base_gains: tuned
    gain_names:
    - k
    - C
    - k_psi
    - k2
    observation: extended
    reward_baseline: twin
    chattering_surge_weight: 3.0
    chattering_yaw_weight: 0.6
    reward_gain_rate: 0.5
  eval_env_kwargs: {}
