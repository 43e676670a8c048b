# RL-SMC on the wide gain box (c: wide, agents.gain_tuning.WIDE_LOG_RANGE: k ×1/32–32, φ2 and γρ1 ×1/256–256, the other gains ×1/8–8),
# the same box as the fixed-gain baseline (python -m agents.tune_fixed); otherwise ppo_gain_tuning.yml.
# Protocol: python train.py --config agents/configs/ppo_gain_tuning_wide.yml --seeds 0-4 --backend processes
# (runs/ppo_gain_tuning_wide/seed<k>/, each selected on 50 validation episodes), then
# python -m agents.ship runs/ppo_gain_tuning_wide (ships the seed best on validation).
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
    c: wide
