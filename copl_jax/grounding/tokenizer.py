"""A word-level tokenizer for the world's small language: object names, prompt templates and instructions.

Text is lowercased and split into words and single punctuation marks; each becomes one id, unknown words
``<unk>``. A sequence is ``<bos> words... <eos>`` padded with ``<pad>`` to a fixed context length; the text tower
pools at ``<eos>``.

The vocabulary is written out rather than derived from the world's tables so that ids stay fixed for a trained
checkpoint: new words go at the END of ``_WORDS``. A test checks that every name in the world, every template and
every instruction is covered.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

SPECIAL_TOKENS = ("<pad>", "<bos>", "<eos>", "<unk>")
PAD_ID, BOS_ID, EOS_ID, UNK_ID = range(len(SPECIAL_TOKENS))
CONTEXT_LENGTH = 16  # the longest template with a two-word name takes 13 tokens with <bos> and <eos>

_WORDS = (
    # punctuation
    ".", ",", "-", "'", "!", "?", ":", ";",
    # the world's blocks, items, animals and biomes (their table names split at "_")
    "sky", "air", "grass", "dirt", "sand", "stone", "water", "log", "leaves", "red", "yellow", "blue", "white",
    "flower", "tall", "mushroom", "bedrock", "cow", "sheep", "pig", "chicken", "spider", "llama", "horse", "item",
    "none", "diamond", "sword", "bucket", "shears", "golden", "axe", "shovel", "milk", "wool", "cobblestone",
    "plains", "forest", "river",
    # common names of things in the world, plurals, and what leads to them (see targets.KNOWLEDGE)
    "tree", "trees", "animal", "animals", "block", "blocks", "plant", "plants", "ground", "cows", "pigs",
    "chickens", "spiders", "llamas", "horses", "flowers", "mushrooms", "logs", "items", "beef", "mutton", "lamb",
    "pork", "porkchop", "bacon", "steak", "leather", "feather", "feathers", "egg", "eggs", "mooshroom", "stew",
    "string", "eye", "wood", "timber", "trunk", "plank", "planks", "leaf", "apple", "sapling", "seed", "seeds",
    "poppy", "rose", "dandelion", "cornflower", "daisy", "rock", "soil",
    # words of the 85 prompt templates
    "a", "bad", "photo", "of", "many", "sculpture", "the", "hard", "to", "see", "low", "resolution", "rendering",
    "graffiti", "cropped", "tattoo", "embroidered", "bright", "clean", "dirty", "dark", "drawing", "my", "plastic",
    "cool", "close", "up", "black", "and", "painting", "pixelated", "jpeg", "corrupted", "blurry", "good", "in",
    "video", "game", "one", "doodle", "origami", "sketch", "toy", "rendition", "large", "nice", "weird", "cartoon",
    "art", "itap", "plushie", "small", "there", "is", "scene", "this",
    # instruction words (the paper's tasks, MineCLIP's prompts, STEVE-1's verbs)
    "hunt", "kill", "combat", "attack", "shear", "harvest", "collect", "chop", "break", "obtain", "get", "gather",
    "mine", "dig", "pick", "fill", "use", "find", "go", "look", "approach", "an", "from", "with", "on", "as",
    "food", "empty", "for", "at", "near", "into", "some", "all",
    # the rest of the paper's negative words (Minecraft video subtitles)
    "village", "house", "iron", "farm", "chest", "dragon", "redstone", "zombie", "door", "armor", "lava", "fish",
    "portal", "wall", "glass", "cave", "stair", "bed", "torch", "fire", "creeper", "island", "slab", "book", "head",
    "button", "skeleton", "potion", "pickaxe", "arrow", "boat", "hopper", "box", "table", "brick", "trap", "dog",
    "bow", "roof", "window", "coal", "hole", "ice", "bone", "stick", "tower",
)
VOCAB: tuple[str, ...] = (*SPECIAL_TOKENS, *_WORDS)
WORD_ID: dict[str, int] = {word: i for i, word in enumerate(VOCAB)}
VOCAB_SIZE = len(VOCAB)
assert len(WORD_ID) == VOCAB_SIZE, "a word appears twice in the vocabulary"

_WORD_PATTERN = re.compile(r"[a-z0-9]+|[^\sa-z0-9]")
_NO_SPACE_BEFORE = frozenset(".,!?:;'-")
_NO_SPACE_AFTER = frozenset("'-")


def split_words(text: str) -> list[str]:
    """Lowercased words and single punctuation marks: "A close-up photo." -> [a, close, -, up, photo, .]."""
    return _WORD_PATTERN.findall(text.lower())


def tokenize(texts: str | Sequence[str], context_length: int = CONTEXT_LENGTH, truncate: bool = False) -> np.ndarray:
    """int32[N, context_length]: ``<bos> ids... <eos> <pad>...`` for each text (a single string counts as N = 1).

    A text longer than ``context_length - 2`` words raises ``ValueError`` unless ``truncate``, which keeps its first
    words and still ends it with ``<eos>`` (the pooling position)."""
    if isinstance(texts, str):
        texts = [texts]
    tokens = np.full((len(texts), context_length), PAD_ID, np.int32)
    for row, text in enumerate(texts):
        ids = [WORD_ID.get(word, UNK_ID) for word in split_words(text)]
        if len(ids) > context_length - 2:
            if not truncate:
                raise ValueError(f"text {text!r} has {len(ids)} tokens; context_length={context_length} fits "
                                 f"{context_length - 2} (pass truncate=True to cut it)")
            ids = ids[: context_length - 2]
        tokens[row, : len(ids) + 2] = [BOS_ID, *ids, EOS_ID]
    return tokens


def detokenize(tokens: np.ndarray) -> list[str]:
    """int[N, L] -> N texts: the words between ``<bos>`` and ``<eos>``, punctuation re-attached."""
    texts = []
    for row in np.asarray(tokens).reshape(-1, np.shape(tokens)[-1]):
        pieces: list[str] = []
        for token in row:
            if token == EOS_ID:
                break
            if token in (BOS_ID, PAD_ID):
                continue
            word = VOCAB[token]
            if pieces and word not in _NO_SPACE_BEFORE and pieces[-1] not in _NO_SPACE_AFTER:
                pieces.append(" ")
            pieces.append(word)
        texts.append("".join(pieces))
    return texts
