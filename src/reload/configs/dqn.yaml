# DQN hyperparameters for SimpleSim (the 5-action discrete variant). Versioned:
# bump `version` whenever a default changes; checkpoints record the whole config.
version: 3
algo: dqn
env:
  normalize: true          # fixed observation scaling
  features: near           # polar + resolution near a target (see ppo.yaml)
  reward: redistributed    # the thesis reward paid when earned, same returns (reload.envs.reward)
train:
  chunk_steps: 16384       # one progress line per chunk (~10-20 s here)
  eval_every: 4
  eval_episodes: 128
rejax:                     # passed to rejax.DQN.create (network is rejax's 64x64)
  num_envs: 32
  num_epochs: 4
  batch_size: 256
  buffer_size: 262144
  fill_buffer: 8192
  learning_rate: 0.0003
  gamma: 0.99
  normalize_rewards: true
  eps_start: 1.0
  eps_end: 0.05
  exploration_fraction: 0.2
  target_update_freq: 1024
  polyak: 0.0
  ddqn: true
  agent_kwargs:
    activation: swish
sb3:
  n_envs: 1
  policy: MlpPolicy
  kwargs:
    learning_starts: 1000
    gamma: 0.99
