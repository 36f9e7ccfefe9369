"""Pretraining data for the grounding model, made on the fly inside the jitted training step: one namespace over
its three modules.

- ``captions``: the object vocabulary, image-level labels from the segmentation, scene captions and the
  instruction captions of clips;
- ``scenes``: random rendered, labelled and captioned scenes of every biome (``sample_scenes``);
- ``clips``: 16-frame windows of the privileged expert doing an instruction (``sample_clips``).

    worlds = data.make_scene_worlds(seed=data.PRETRAIN_SEED)
    batch = data.sample_scenes(key, worlds, 64)        # Scenes: rgb uint8[64, 40, 64, 3], seg, labels, tokens
"""

from copl_jax.grounding.captions import (CAPTION_TEMPLATES, CLASS_TO_WORD, CLIP_TASK_SETS, IS_OBJECT, IS_STUFF,
                                         MAX_CAPTION_WORDS, NUM_WORDS, VOCAB_WORDS, caption_table, caption_tokens,
                                         instruction_captions, labels_from_counts, long_instruction, word_labels,
                                         word_pixel_counts)
from copl_jax.grounding.clips import CLIP_FRAMES, CLIP_WARMUP, ClipSource, expert_clip, make_clip_sources, sample_clips
from copl_jax.grounding.scenes import (AERIAL_HEIGHT, AERIAL_PITCH, BIOME_WEIGHT, DROP_PROB, DROP_SLOTS, FREE_PITCH,
                                       FREE_PITCH_PROB, MOB_ALIVE_PROB, MOB_BEARING_SPREAD, MOB_DISTANCE,
                                       MOB_IN_VIEW_PROB, MOB_SLOTS, NEAR_DISTANCE, PITCH_PROBS, PITCHES,
                                       PRETRAIN_SEED, ZOOM_FOV, Scenes, SceneWorlds, aerial_eye, aim_at,
                                       check_probabilities, make_scene_worlds, sample_pose, sample_scene,
                                       sample_scene_state, sample_scenes)

__all__ = [
    "AERIAL_HEIGHT", "AERIAL_PITCH", "BIOME_WEIGHT", "CAPTION_TEMPLATES", "CLASS_TO_WORD", "CLIP_FRAMES",
    "CLIP_TASK_SETS", "CLIP_WARMUP", "ClipSource", "DROP_PROB", "DROP_SLOTS", "FREE_PITCH", "FREE_PITCH_PROB",
    "IS_OBJECT", "IS_STUFF", "MAX_CAPTION_WORDS", "MOB_ALIVE_PROB", "MOB_BEARING_SPREAD", "MOB_DISTANCE",
    "MOB_IN_VIEW_PROB", "MOB_SLOTS", "NEAR_DISTANCE", "NUM_WORDS", "PITCHES", "PITCH_PROBS", "PRETRAIN_SEED",
    "SceneWorlds", "Scenes", "VOCAB_WORDS", "ZOOM_FOV", "aerial_eye", "aim_at", "caption_table", "caption_tokens",
    "check_probabilities", "expert_clip", "instruction_captions", "labels_from_counts", "long_instruction",
    "make_clip_sources", "make_scene_worlds", "sample_clips", "sample_pose", "sample_scene", "sample_scene_state", "sample_scenes",
    "word_labels", "word_pixel_counts",
]
