# ND_CLIP-style novelty reward (predictor of the frozen image embedding)
name: ndclip
