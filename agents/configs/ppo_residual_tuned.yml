# RL-SMC as a residual on the tuned fixed gains (issue 15 item 3; RL Zoo hyperparameter format, env_kwargs are
# this project's addition). θ = θ_tuned · exp(c·a): a = 0 is the tuned AISMC-NDO (agents/pretrained/tuned_gains.json,
# CMA-ES with the paper-scenario constraint), each episode starts there. The agent acts on the gains whose ±0.25
# action steps move the validation IAE most (results/headroom/sensitivity.csv: k, kψ, k2; C because the bandwidth
# cap k/√C sets it), sees the extended observation (wave-frequency level, reference curvature/speed ahead, time
# since convergence) and is rewarded against the baseline twin (reward = tuned controller's cost − agent's cost on
# the same episode: 0 for a = 0). The chattering term weighs the channels 3 : 0.6 (chattering_surge_weight,
# chattering_yaw_weight): the tuned gains' yaw chattering is 4.9× their surge chattering on the validation
# episodes, so each channel's relative change counts the same, and the term's total for the tuned gains is the
# plain sum's (3 × 0.0356 + 0.6 × 0.176 ≈ 0.0356 + 0.176). Weighing surge up without holding the total
# (5 : 1, agents/configs/ppo_residual_tuned_w5.yml) made chattering 1.7× heavier against precision.
# Default gain bounds (multipliers 0.5–2, bandwidth cap 1.34 × the default k/√C).
# The shipped RL-SMC (agents/pretrained/) is chosen by `python -m agents.ship` from `train.py --config
# agents/configs/ppo_residual_tuned.yml --seeds 0-4`; results over the five seeds: results/rl_seeds/.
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
    chattering_surge_weight: 3.0
    chattering_yaw_weight: 0.6
    reward_gain_rate: 0.5
