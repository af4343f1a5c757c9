# Search space for `reload sweep --algo ppo-rnn` (the recurrent PPO over target
# sets, reload.train.ppo_set). Keys are dotted paths into reload/configs/ppo-rnn.yaml;
# the value formats are those of sweeps/ppo.yaml. The packaged value of every key
# lies inside its range, so the first trial is the packaged config.
ppo.learning_rate: {type: loguniform, low: 1.0e-4, high: 1.0e-3}
ppo.clip_eps: {type: uniform, low: 0.1, high: 0.3}
ppo.ent_coef: {type: choice, values: [0.0, 0.001, 0.01]}
ppo.num_epochs: {type: int, low: 1, high: 4}
ppo.num_steps: {type: choice, values: [32, 64, 128]}
ppo.hidden: {type: choice, values: [32, 64, 128]}
ppo.anneal_lr: {type: choice, values: [false, true]}
