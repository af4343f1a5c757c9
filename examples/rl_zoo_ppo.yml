# RL Zoo (rl_zoo3) hyperparameters for PPO on reload's continuous id, used by
# examples/rl_zoo.py:  python -m rl_zoo3.train --algo ppo --env reload/SimpleSim-v0
#   --gym-packages reload --conf-file examples/rl_zoo_ppo.yml
# Loosely after reload's own PPO config (src/reload/configs/ppo.yaml) without its
# observation features and redistributed reward, which RL Zoo does not know.
reload/SimpleSim-v0:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 8
  normalize: true
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  policy_kwargs: "dict(net_arch=[128, 128], activation_fn=nn.Tanh)"
