# the grounding model shipped in copl_jax/grounding/assets (or a directory with grounding.npz + manifest.json)
name: pretrained
path: null
