# Residual torque on the tuned AISMC-NDO (issue 15 item 3, the alternative to gain scheduling): the tuned gains
# stay fixed and the agent adds τ_res = residual_bound · a · τ_max (a ∈ [-1, 1]², bound 0.2) to the controller's
# command (the sum saturated at τ_max), seeing the extended observation and rewarded against the baseline twin
# (a = 0 earns 0). Same PPO settings as ppo_residual_tuned.yml. One seed, compared on validation episodes only
# (the held-out set is not opened for it). Result (seed 0, 1 M steps, 428 s): best validation return −2.74, worse
# than the tuned controller (0) and than every gain-residual seed (+1.33 to +6.19); results/rl_seeds/runs/torque-seed0/.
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
    mode: residual
    base_gains: tuned
    observation: extended
    reward_baseline: twin
    reward_gain_rate: 0.5
