# hunt a mushroom cow; hunt a spider; hunt a llama; hunt a horse
name: hunting_unseen
total_steps: 2000000  # the paper's budget per seed
