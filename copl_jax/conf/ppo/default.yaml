# Faster on a CPU: more envs (batched rendering and ViT), shorter rollouts; the rest as the paper
name: default
num_envs: 32
num_steps: 120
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
