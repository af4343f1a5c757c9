# PPO hyperparameters for SimpleSim (continuous twist). Versioned: bump
# `version` whenever a default changes; checkpoints record the whole config.
version: 3
algo: ppo
env:
  normalize: true          # fixed observation scaling (the observation format's scale, reload.sim.observations)
  features: near           # polar (distance, bearing cos/sin, in-view flag per target)
                           # + exp(-d/25) and tanh(offset/25): resolution near a target
  reward: redistributed    # the thesis reward paid when earned, same returns (reload.envs.reward)
train:
  chunk_steps: 131072      # env steps per seed per jitted call (one progress line each)
  eval_every: 2            # evaluate every this many chunks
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
  normalize_rewards: true  # returns reach ~3000; rejax clips value updates at clip_eps
  agent_kwargs:
    hidden_layer_sizes: [128, 128]
    activation: tanh
sb3:                       # stable-baselines3 PPO keyword arguments (--backend sb3)
  n_envs: 8
  policy: MlpPolicy
  kwargs:
    n_steps: 256
    batch_size: 256
    gamma: 0.99
