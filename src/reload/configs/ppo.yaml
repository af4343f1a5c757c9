# PPO hyperparameters for SimpleSim (continuous twist). Versioned: bump
# `version` whenever a default changes; checkpoints record the whole config.
version: 1
algo: ppo
env:
  normalize: true          # fixed observation scaling (reload.envs.gymnax_env.obs_scale)
train:
  chunk_steps: 262144      # env steps per seed per jitted call (one progress line each)
  eval_every: 1            # evaluate every this many chunks
  eval_episodes: 128       # fixed training-evaluation episodes (not the harness's)
rejax:                     # passed to rejax.PPO.create
  num_envs: 64
  num_steps: 128
  num_epochs: 4
  num_minibatches: 8
  learning_rate: 0.0003
  max_grad_norm: 0.5
  gamma: 0.99
  gae_lambda: 0.95
  clip_eps: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  normalize_rewards: false
  agent_kwargs:
    hidden_layer_sizes: [64, 64]
    activation: tanh
sb3:                       # stable-baselines3 PPO keyword arguments (--backend sb3)
  n_envs: 8
  policy: MlpPolicy
  kwargs:
    n_steps: 256
    batch_size: 256
    gamma: 0.99
