# chop a tree
name: chop_tree
total_steps: 1000000  # the paper's budget per seed
