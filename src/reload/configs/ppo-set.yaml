# PPO over target sets (reload's own JAX PPO, reload.train.ppo_set) for SimpleSim:
# a permutation-invariant network (reload.policies.networks.SetActorCritic) on the
# relative+counts observation. Versioned: bump `version` whenever a default changes.
version: 2
algo: ppo-set
env:
  reward: redistributed    # the thesis reward paid when earned, same returns (reload.envs.reward)
train:
  chunk_steps: 131072      # env steps per seed per jitted call (one progress line each)
  eval_every: 2            # evaluate every this many chunks
  eval_episodes: 128       # fixed training-evaluation episodes (not the harness's)
ppo:
  num_envs: 64
  num_steps: 128
  num_epochs: 4
  num_minibatches: 8
  learning_rate: 0.0003
  anneal_lr: true         # linear to 0 over --timesteps (version 2)
  max_grad_norm: 0.5
  gamma: 0.99
  gae_lambda: 0.95
  clip_eps: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  normalize_rewards: true
  hidden: 64
  activation: tanh
