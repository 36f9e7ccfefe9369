# task representation: text embedding of the target word (LCRL[t])
name: lcrl_t
