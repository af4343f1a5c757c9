# SAC hyperparameters for SimpleSim (continuous twist). Versioned: bump
# `version` whenever a default changes; checkpoints record the whole config.
version: 3
algo: sac
env:
  normalize: true          # fixed observation scaling
  features: near           # polar + resolution near a target (see ppo.yaml)
  reward: redistributed    # the thesis reward paid when earned, same returns (reload.envs.reward)
train:
  chunk_steps: 32768       # one progress line per chunk (~10 s here with 2 seeds)
  eval_every: 4
  eval_episodes: 128
rejax:                     # passed to rejax.SAC.create
  num_envs: 256            # transitions collected per iteration
  num_epochs: 32           # gradient steps per iteration: 1 update per 8 env steps
  batch_size: 256
  buffer_size: 131072
  fill_buffer: 8192
  learning_rate: 0.0003
  gamma: 0.99
  normalize_rewards: true
  polyak: 0.98             # applied once per iteration (= 32 updates)
  target_update_freq: 1
  hidden_layer_sizes: [64, 64]
  agent_kwargs:
    activation: relu
sb3:
  n_envs: 1
  policy: MlpPolicy
  kwargs:
    learning_starts: 1000
    gamma: 0.99
