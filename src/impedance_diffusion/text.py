"""Free-text scene descriptions -> object phrases ("two red chairs and a person" -> two phrases).

Plain string processing with no knowledge of images or of the impedance database, so both the readers
(which produce descriptions) and retrieval (which resolves phrases to classes) can use it. Nothing here
raises on odd input: a text that names nothing gives no phrases.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass

logger = logging.getLogger(__name__)

_NUMBER_WORDS = {
    "a": 1, "an": 1, "one": 1, "single": 1, "two": 2, "both": 2, "pair": 2, "three": 3, "four": 4,
    "five": 5, "six": 6, "seven": 7, "eight": 8, "nine": 9, "ten": 10, "eleven": 11, "twelve": 12,
}  # fmt: skip
_COLOURS = frozenset({
    "red", "green", "blue", "yellow", "orange", "purple", "violet", "pink", "black", "white", "grey",
    "gray", "brown", "beige", "silver", "golden", "gold", "cyan", "magenta", "teal", "navy", "dark",
    "light", "bright", "pale", "colored", "coloured", "multicolored", "multi-colored", "striped",
})  # fmt: skip
# Words that carry no obstacle identity: articles, counts, generic nouns, positions, image-frame words,
# and the drones themselves.
_FILLER = frozenset({
    "the", "this", "that", "these", "those", "its", "their", "of", "in", "on", "at", "to", "from", "into",
    "by", "is", "are", "be", "was", "were", "has", "have", "there", "here", "it", "they", "also", "other",
    "another", "some", "several", "multiple", "many", "few", "various", "different", "each", "every",
    "all", "total", "following", "more", "obstacle", "obstacles", "object", "objects", "item", "items",
    "thing", "things", "present", "visible", "located", "placed", "positioned", "seen", "shown", "appears",
    "appear", "image", "picture", "photo", "scene", "view", "arena", "top", "bottom", "left", "right",
    "center", "centre", "middle", "corner", "side", "sides", "edge", "upper", "lower", "half", "part",
    "far", "end", "near", "close", "either", "area", "region", "space", "rest", "empty", "up", "down",
    "background", "floor", "ground", "surface", "above", "below", "overhead", "viewed", "with", "drone",
    "drones", "quadcopter", "quadcopters", "uav", "uavs", "crazyflie", "crazyflies",
})  # fmt: skip
_PREFIX_RE = re.compile(
    r"^(?:(?:the|this)\s+(?:image|picture|photo|scene|drone\s+arena|arena)\s+"
    r"(?:shows|contains|depicts|has|includes|features)|in\s+(?:the|this)\s+(?:image|picture|scene|arena)|"
    r"i\s+(?:can\s+)?see|we\s+(?:can\s+)?see|you\s+can\s+see|there\s+(?:is|are|appears?\s+to\s+be|seems?\s+to\s+be)|"
    r"the\s+(?:only\s+)?obstacles?\s+(?:present\s+|visible\s+)?(?:is|are|include|includes)|"
    r"(?:the\s+)?obstacles?\s+(?:present|visible|detected)|on\s+the\s+white\s+background|"
    r"it\s+(?:is|looks\s+like)|this\s+is)\b[\s,:]*",
    re.IGNORECASE,
)
_NEGATION_RE = re.compile(r"^(?:no|not|none|without|nothing|nobody|neither|nor)\b", re.IGNORECASE)
_SEPARATOR_RE = re.compile(
    r"\n|[;:,!?()]|\.(?=\s|$)|(?:^|\s)(?:\d+[.)]|[-*\u2022])(?=\s)|"
    r"\b(?:and|or|plus|as\s+well\s+as|along\s+with|together\s+with|next\s+to|near|beside|besides|behind|"
    r"in\s+front\s+of|between|past|pushing|sitting\s+on|standing\s+on|leaning\s+on|"
    r"on\s+top\s+of|while|whereas|but)\b",
    re.IGNORECASE,
)
# "X with Y behind it": the "with" introduces a second obstacle placed relative to the first.
_WITH_RELATIVE_RE = re.compile(
    r"\bwith\b(?=[^,;.\n]{0,80}?\b(?:behind|in\s+front\s+of|next\s+to|near|beside|around|under|inside|through|"
    r"on\s+either\s+side\s+of|on\s+each\s+side\s+of)\s+(?:it|them)\b)",
    re.IGNORECASE,
)
_WORD_RE = re.compile(r"[a-z][a-z'-]*|\d+", re.IGNORECASE)
MAX_DESCRIPTION_CHARS = 20_000
"""Longer descriptions are cut before splitting (a VLM description is a few hundred characters)."""


@dataclass(frozen=True)
class ObjectPhrase:
    """One obstacle mention in a free-text description.

    Attributes:
        text: the phrase, lead-in words such as "there are" removed (``"two red chairs"``).
        count: the number it states (``2`` for "two chairs", ``1`` for "a chair"), None if none is given.
    """

    text: str
    count: int | None


def _words(text: str) -> list[str]:
    return [w.lower() for w in _WORD_RE.findall(text)]


def _content_words(text: str) -> list[str]:
    """Words that can name an obstacle: not filler, not a count, not a colour."""
    return [w for w in _words(text) if _is_content(w)]


def _colour_only(text: str) -> bool:
    """True for fragments like "a blue" or "red": colour words, articles and counts only."""
    core = [w for w in _words(text) if w not in _NUMBER_WORDS and not w.isdigit() and w != "the"]
    return bool(core) and all(w in _COLOURS for w in core)


def _count(text: str) -> int | None:
    for word in _WORD_RE.findall(text.lower()):
        if word.isdigit():
            return int(word)
        if word in _NUMBER_WORDS:
            return _NUMBER_WORDS[word]
        if word not in _COLOURS and word not in ("the", "of", "about", "exactly", "only"):
            return None
    return None


_TRAILING_PREP_RE = re.compile(
    r"\b(?:on|in|at|near|close|to|towards?|along|across|from|seen|viewed|located|placed)\b", re.IGNORECASE
)


def _is_content(word: str) -> bool:
    word = word.lower()
    return not (word in _FILLER or word in _NUMBER_WORDS or word in _COLOURS or word.isdigit())


def _strip_location(text: str) -> str:
    """Drop trailing phrases that only say where or how ("in the top left corner", "seen from above")."""
    last_content_end = max((m.end() for m in _WORD_RE.finditer(text) if _is_content(m.group())), default=-1)
    if last_content_end < 0:
        return text
    match = _TRAILING_PREP_RE.search(text, last_content_end)
    return text[: match.start()].rstrip(" ,") if match else text


def _strip_prefixes(text: str) -> str:
    previous = None
    while previous != text:
        previous = text
        text = _PREFIX_RE.sub("", text.strip()).strip()
    return text


def split_object_phrases(text: str) -> list[ObjectPhrase]:
    """Split a scene description into one phrase per obstacle mention.

    The description is cut at punctuation, line breaks, list markers (``1.``, ``-``) and connectives
    (and, or, next to, near, between, behind, pushing, sitting on ...). Lead-ins ("the image shows",
    "there are", "I can see") are removed; fragments that are negated ("no people") or name nothing
    ("the top left corner", "several obstacles") are dropped; fragments holding only colour words
    ("a blue" in "a blue and white pole") are joined to the next one.

    Args:
        text: free text from a VLM (any case, any punctuation).

    Returns:
        The object phrases in order of appearance; empty when the text names nothing.
    """
    if len(text) > MAX_DESCRIPTION_CHARS:
        logger.warning("scene description of %d characters cut to %d", len(text), MAX_DESCRIPTION_CHARS)
        text = text[:MAX_DESCRIPTION_CHARS]
    text = _WITH_RELATIVE_RE.sub(",", text)
    fragments = [f.strip(" \t.-*\u2022'\"") for f in _SEPARATOR_RE.split(text)]
    phrases: list[str] = []
    pending = ""
    for fragment in fragments:
        fragment = _strip_location(" ".join(_strip_prefixes(fragment).split()))
        if not fragment or _NEGATION_RE.match(fragment):
            continue
        if _colour_only(fragment):
            pending = f"{pending} and {fragment}" if pending else fragment
            continue
        if pending:
            fragment, pending = f"{pending} and {fragment}", ""
        if _content_words(fragment):
            phrases.append(fragment)
    return [ObjectPhrase(text=p, count=_count(p)) for p in phrases]
