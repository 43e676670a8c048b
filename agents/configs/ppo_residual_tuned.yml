# RL-SMC as a residual on the tuned fixed gains (issue 15 item 3; RL Zoo hyperparameter format, env_kwargs are
# this project's addition). θ = θ_tuned · exp(c·a): a = 0 is the tuned AISMC-NDO (agents/pretrained/tuned_gains.json),
# each episode starts there. The agent acts on the gains whose ±0.5 log-multiplier steps move the return most on
# validation episodes (k, C, k_psi, k2; the other six change it by < 0.3 of ~120), sees the extended observation
# (wave-frequency level, reference curvature/speed ahead, time since convergence) and is rewarded against the
# baseline twin (reward = tuned controller's cost − agent's cost on the same episode: 0 for a = 0).
# Default gain bounds (multipliers 0.5–2, bandwidth cap 1.34 × the default k/√C).
# Measured against the ROUND-1 tuned gains (DE, box ×0.5–2), before the CMA-ES wide-box gains replaced them:
# one seed (0), 1e6 steps, 753 s on the shared 2-core machine; validation seeds 200000-200049: IAE 0.738× those
# tuned gains [0.712, 0.771]; but the constant a = (1, 0, 0, 0) (k ×2 from them) gave 0.682×: most of that gain
# was their own suboptimality. Not yet re-run on the new tuned gains. Not shipped.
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
