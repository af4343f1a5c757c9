# PPO over egocentric map images (reload's own JAX PPO, reload.train.ppo_set) for
# SimpleSim: a small CNN (reload.policies.networks.CNNActorCritic) on the map+counts
# observation (reload.sim.map_obs). The PPO keys are ppo-set's, so that the two
# compare at one algorithm and one step budget; only the network and its
# activation differ. Versioned: bump `version` whenever a default changes.
version: 1
algo: ppo-cnn
env:
  reward: redistributed    # the thesis reward paid when earned, same returns (reload.envs.reward)
train:
  chunk_steps: 32768       # env steps per seed per jitted call (a CNN step costs far more)
  eval_every: 2            # evaluate every this many chunks
  eval_episodes: 128       # fixed training-evaluation episodes (not the harness's)
ppo:
  num_envs: 64
  num_steps: 128
  num_epochs: 4
  num_minibatches: 8
  learning_rate: 0.0003
  anneal_lr: true
  max_grad_norm: 0.5
  gamma: 0.99
  gae_lambda: 0.95
  clip_eps: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  normalize_rewards: true
  hidden: 64
  activation: relu
