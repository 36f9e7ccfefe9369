# task representation: text embedding of the whole instruction (LCRL[i])
name: lcrl_i
