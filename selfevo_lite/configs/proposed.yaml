# TrainConfig for method 'proposed' (see common.md beside this file; units in experiments.TrainConfig)
total_steps: 200000
learning_rate: 0.0003
buffer_size: 200000
batch_size: 256
tau: 0.005
gamma: 0.99
learning_starts: 1000
train_freq: 1
gradient_steps: 1
ent_coef: auto
net_arch: [256, 256]
eval_every: 2500
eval_episodes: 5
eval_seed: 500000
checkpoint_every: 2500
torch_threads: 1
env:
  decision_steps: 5
# start the actor at lambda ~ 0.02 (the basic model) and eta = 2.5 (n = 2, the bc_rho grid: discretise.ETA_DEFAULT + 0.5);
# our choice: the paper does not say how the actor is initialised
init_lambda: 0.02
init_weight_scale: 0.01
