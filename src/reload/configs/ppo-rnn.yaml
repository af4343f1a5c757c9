# PPO over target sets with memory (a GRU after the set pooling; reload.train.ppo_set)
# for SimpleSim, on the plain relative observation: the memory must keep what
# the counts would tell. Versioned: bump `version` whenever a default changes.
version: 1
algo: ppo-rnn
env:
  reward: redistributed    # the thesis reward paid when earned, same returns (reload.envs.reward)
train:
  chunk_steps: 131072      # env steps per seed per jitted call (one progress line each)
  eval_every: 2            # evaluate every this many chunks
  eval_episodes: 128       # fixed training-evaluation episodes (not the harness's)
ppo:                       # fewer, larger minibatches than ppo-set: each one runs the
  num_envs: 64             # GRU through its envs' whole rollouts, one step after another
  num_steps: 64
  num_epochs: 2
  num_minibatches: 2
  learning_rate: 0.0003
  anneal_lr: false
  max_grad_norm: 0.5
  gamma: 0.99
  gae_lambda: 0.95
  clip_eps: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  normalize_rewards: true
  hidden: 64
  activation: tanh
