# PPO search space for `reload sweep --algo ppo` (reload.train.sweep).
# Each key is a dotted path into the training config (reload/configs/ppo.yaml);
# each value says how to draw it:
#   {type: loguniform, low: A, high: B}   a float, log-uniform on [A, B] (0 < A < B)
#   {type: uniform,    low: A, high: B}   a float, uniform on [A, B] (A < B)
#   {type: int,        low: A, high: B}   an integer in A..B, both included (A < B)
#   {type: choice,     values: [...]}     one of the values (a non-empty list)
# Write exponents with a dot (1.0e-4): YAML reads 1e-4 as a string (accepted anyway).
# The packaged value of every key lies inside its range, so the sweep's first
# trial is the packaged config (the baseline), run under the same budget.
rejax.learning_rate: {type: loguniform, low: 1.0e-4, high: 1.0e-3}
rejax.clip_eps: {type: uniform, low: 0.1, high: 0.3}
rejax.ent_coef: {type: choice, values: [0.0, 0.001, 0.01]}
rejax.num_epochs: {type: int, low: 2, high: 8}
rejax.gamma: {type: choice, values: [0.98, 0.99, 0.995]}
rejax.gae_lambda: {type: uniform, low: 0.9, high: 0.98}
