# The paper's PPO table (4 envs x 1000 steps per update; the paper uses 2000 for multi-task runs)
name: paper
num_envs: 4
num_steps: 1000
epochs: 8
minibatches: 4
chunk_length: 10
gamma: 0.99
gae_lambda: 0.95
clip: 0.2
value_clip: 0.2
entropy_coef: 0.005
value_coef: 0.5
lr: 1.0e-4
max_grad_norm: 10.0
normalize_advantages: true
