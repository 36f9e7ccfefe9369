# task representation: one-hot task index (One-Hot); cannot generalise to unseen tasks
name: onehot
