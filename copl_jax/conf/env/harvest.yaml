# milk a cow; shear a sheep; harvest a flower; harvest leaves
name: harvest
total_steps: 1500000  # the paper's budget per seed
