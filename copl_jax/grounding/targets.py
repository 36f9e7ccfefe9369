"""From an instruction to the target word, and from a target word to the world's ground-truth classes.

The paper asks GPT-4 which entity the agent must aim at ("Harvest wool" -> sheep). This world is small enough
for a rule: a table of what each thing is called (one canonical name per kind of thing the camera can show), a
knowledge table of what leads to what (wool -> sheep, log -> tree), and a longest-match scan of the instruction.

    extract_target("shear a mushroom cow")   # -> "mushroom cow"
    extract_target("Get mutton as food")     # -> "sheep"
    target_class_ids("flower")               # -> ids of the four flower classes, for the oracle map
"""

from __future__ import annotations

from copl_jax.grounding.tokenizer import split_words
from copl_jax.world.classes import CLASS, CLASS_NAMES


def _canonical_word(class_name: str) -> str:
    # The names a player uses: every flower colour is "a flower" ("harvest a flower" accepts any) and a log is
    # what makes a tree; everything else is its class name with spaces.
    if class_name.endswith("_flower"):
        return "flower"
    return {"log": "tree", "red_mushroom": "mushroom"}.get(class_name, class_name.replace("_", " "))


# What each ground-truth class is called as a target; TARGET_WORDS lists the names once each, in class order.
CLASS_WORD: dict[str, str] = {name: _canonical_word(name) for name in CLASS_NAMES}
TARGET_WORDS: tuple[str, ...] = tuple(dict.fromkeys(CLASS_WORD.values()))

# Things an instruction may name instead of the entity to aim at, and that entity (Minecraft knowledge).
KNOWLEDGE: dict[str, str] = {
    "wool": "sheep", "mutton": "sheep", "lamb": "sheep",
    "milk": "cow", "milk bucket": "cow", "beef": "cow", "steak": "cow", "leather": "cow",
    "pork": "pig", "porkchop": "pig", "bacon": "pig",
    "feather": "chicken", "egg": "chicken",
    "mooshroom": "mushroom cow", "mushroom stew": "mushroom cow",
    "string": "spider", "spider eye": "spider",
    "log": "tree", "wood": "tree", "timber": "tree", "trunk": "tree", "plank": "tree",
    "leaf": "leaves", "apple": "leaves", "sapling": "leaves",
    "seed": "tall grass",
    "poppy": "flower", "rose": "flower", "dandelion": "flower", "cornflower": "flower", "daisy": "flower",
    "cobblestone": "stone", "rock": "stone",
    "soil": "dirt",
    "water bucket": "water",
}

# Words after "with" name the tools held ("hunt a cow on plains with a diamond sword"); a target found there only
# counts when nothing outside does ("fill a bucket with water").
_INSTRUMENT_WORD = "with"
_CLAUSE_END = frozenset(".,;:!?")


def _phrase_table() -> dict[tuple[str, ...], tuple[str, bool]]:
    """Word sequence -> (target word, names the entity directly), with plural forms."""
    table: dict[tuple[str, ...], tuple[str, bool]] = {}
    entries = [(alias, target, False) for alias, target in KNOWLEDGE.items()]
    entries += [(name.replace("_", " "), word, True) for name, word in CLASS_WORD.items()]
    entries += [(word, word, True) for word in TARGET_WORDS]
    for phrase, target, direct in entries:
        words = tuple(phrase.split())
        table[words] = (target, direct)
        if not words[-1].endswith("s"):  # "cows", "mushroom cows", "logs"; odd plurals ("skys") never match
            table.setdefault((*words[:-1], words[-1] + "s"), (target, direct))
    return table


_PHRASES = _phrase_table()
_LONGEST_PHRASE = max(len(p) for p in _PHRASES)


def extract_target(instruction: str) -> str:
    """The canonical target word (one of ``TARGET_WORDS``) that ``instruction`` asks the agent to aim at.

    The instruction is scanned left to right taking the longest known phrase at each word, so "mushroom cow" beats
    "cow". Among the phrases found, those outside a "with ..." tool clause come first; then one naming the entity
    directly beats one from ``KNOWLEDGE`` ("collect milk from a mushroom cow" -> mushroom cow, not cow); then the
    earliest wins. ``ValueError`` naming the instruction and the known targets when nothing is found."""
    words = split_words(instruction)
    in_tool_clause, inside = [], False
    for word in words:
        inside = (inside or word == _INSTRUMENT_WORD) and word not in _CLAUSE_END
        in_tool_clause.append(inside)

    found: list[tuple[tuple[bool, bool, int], str]] = []
    i = 0
    while i < len(words):
        for length in range(min(_LONGEST_PHRASE, len(words) - i), 0, -1):
            match = _PHRASES.get(tuple(words[i:i + length]))
            if match is not None:
                target, direct = match
                found.append(((in_tool_clause[i], not direct, i), target))
                i += length
                break
        else:
            i += 1
    if not found:
        raise ValueError(f"no known target in instruction {instruction!r}; known targets: {', '.join(TARGET_WORDS)}"
                         f" (or a word that leads to one: {', '.join(sorted(KNOWLEDGE))})")
    return min(found)[1]


def target_class_ids(word: str) -> tuple[int, ...]:
    """Ground-truth class ids a target word covers ("flower" -> the four flower classes, "tree" -> log).

    For the oracle confidence map and grounding evaluation only: the policy never sees ground truth."""
    ids = tuple(CLASS[name] for name, w in CLASS_WORD.items() if w == word)
    if not ids:
        raise ValueError(f"target word {word!r} names no class of this world; known targets: {', '.join(TARGET_WORDS)}")
    return ids
