# MineCLIP-style clip reward (16-frame window, 31 negative prompts)
name: mineclip
