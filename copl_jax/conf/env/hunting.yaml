# hunt a cow; hunt a sheep; hunt a pig; hunt a chicken
name: hunting
total_steps: 2000000  # the paper's budget per seed
