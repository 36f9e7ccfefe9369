# shear a sheep
name: shear_sheep
total_steps: 1000000  # the paper's budget per seed
