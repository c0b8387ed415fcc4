"""The offline planner's clause grammar: instruction text → placement clauses, each a relation
with the phrase of the object(s) it moves and the phrase of its reference, as written.

It knows words, not scenes: which objects a phrase names is the resolver's business
(`hoigen.planner.llm.offline`). Covered: placement verbs ("put", "push", "slide", "drag",
"pick up" ...), particles ("over", "back", "a bit"), prepositions of `on` / `adjacent`
("on top of", "next to", "2 m north of", "closer to"), walls and corners ("against the wall",
"into the north-east corner"), facing ("face the chair to the desk", "... facing the tv"),
"and" / "then" / commas between clauses, objects waiting for a place ("put the lamp and the
chair next to the sofa", "take the box and put it on the desk"), pronouns and quantifiers.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

# --- words ----------------------------------------------------------------------------------------

DETERMINERS = {
    "the", "a", "an", "my", "your", "our", "this", "that", "these", "those", "some", "his", "her",
    "their",
}
PRONOUNS = {"it", "them", "itself", "themselves", "they"}
PEOPLE = {"me", "us", "myself", "ourselves", "you", "yourself"}
# Quantifiers before a plural: how many objects they mean (None: every one that matches).
QUANTIFIERS: dict[str, int | None] = {
    "all": None, "every": None, "each": None, "both": 2, "two": 2, "three": 3, "four": 4,
}
_FILLER_TAIL = re.compile(r"\s+(?:for me|please|thanks|thank you|now|too|as well)$")
# Words between a verb, its object and the preposition that say nothing about the place.
_PARTICLES = (
    r"over|back|up|down|out|along|across|around|away|just|slightly|a\s+bit|a\s+little|"
    r"a\s+little\s+bit|all\s+the\s+way|here|there|right\s+over"
)
_PARTICLE_TAIL = re.compile(rf"(?:\s+(?:{_PARTICLES}))+$")
_PARTICLE_HEAD = re.compile(rf"^(?:(?:{_PARTICLES})\s+)+")


def words(text: str) -> list[str]:
    """Lower-case words and numbers of `text` ('_' splits words)."""
    return re.findall(r"[a-z]+|\d+(?:\.\d+)?", text.lower().replace("_", " "))


def singular(word: str) -> str:
    """'boxes' → 'box', 'chairs' → 'chair' (good enough for object nouns)."""
    if len(word) > 4 and word.endswith("es") and word[:-2].endswith(("x", "s", "ch", "sh")):
        return word[:-2]
    if len(word) > 3 and word.endswith("s") and not word.endswith("ss"):
        return word[:-1]
    return word


def clean_phrase(phrase: str) -> str:
    """A noun phrase without fillers, particles and leading determiners: 'the big box over' →
    'big box'."""
    phrase = _FILLER_TAIL.sub("", phrase.strip().lower().rstrip(".!?"))
    phrase = _PARTICLE_HEAD.sub("", _PARTICLE_TAIL.sub("", phrase))
    out = phrase.split()
    while out and out[0] in DETERMINERS:
        out = out[1:]
    return " ".join(out)


@dataclass(frozen=True)
class Quantity:
    """What a noun phrase asks for: its words, and how many objects (1 for a singular noun,
    None for 'all' / a bare plural, N for 'both' / 'two')."""

    words: list[str]
    count: int | None = 1
    plural: bool = False


def quantity(phrase: str) -> Quantity:
    """'all the boxes' → (['boxes'], None, plural); 'both chairs' → (['chairs'], 2, plural)."""
    ws = [w for w in words(clean_phrase(phrase)) if w not in DETERMINERS and w != "of"]
    count: int | None = 1
    plural = False
    if ws and ws[0] in QUANTIFIERS:
        count, plural, ws = QUANTIFIERS[ws[0]], True, ws[1:]
    elif ws and singular(ws[-1]) != ws[-1]:
        count, plural = None, True
    return Quantity(ws, count, plural)


# --- clauses --------------------------------------------------------------------------------------

_LEAD = re.compile(
    r"^(?:(?:please|kindly|now|also|first|next|finally|then|and|ok|okay)\s+|"
    r"(?:could|can|would|will)\s+you\s+(?:please\s+)?|i\s+(?:want|would like|need)\s+(?:you\s+)?to\s+|"
    r"let'?s\s+|let\s+us\s+)+"
)
_VERB = re.compile(
    r"^(?P<verb>put|place|move|set|bring|carry|take|push|pull|slide|drag|position|stand|shift|"
    r"relocate|lay|get|grab|lift|pick\s+up|pick|fetch|shove|nudge|scoot|tuck|haul|wheel|roll)"
    r"\s+(?P<rest>.+)$"
)
# Verbs that only take hold of an object; where it goes follows ("take the box and put it ...").
_HOLD_VERBS = {"take", "grab", "lift", "pick up", "pick", "fetch", "get"}
_NUMBER = r"(?:\d+(?:\.\d+)?|\.\d+|a|one|two|three|half a)"
_UNIT = r"(?:m|meters?|metres?|cm|centimet(?:er|re)s?|ft|feet|foot)"
_DIST = rf"(?:{_NUMBER}\s*{_UNIT}\s+(?:away\s+)?(?:to\s+the\s+|on\s+the\s+)?)"
_COMPASS = r"(?:north|south)?[\s-]*(?:east|west)?"
_WALL_SIDE = r"(?:(?:north|south|east|west)(?:ern)?\s+)?"
# (pattern, relation, direction or None for "pick a free side"); the longest match wins a tie.
# Relations beyond the program's: 'closer' (adjacent on the side it stands at, nearer), 'wall'
# and 'corner' (against one or two walls).
_PREPOSITIONS: tuple[tuple[str, str, str | None], ...] = (
    (r"on\s+top\s+of|onto|on\s+to|upon|on", "on", None),
    *(
        (rf"{_DIST}?(?:to\s+the\s+|on\s+the\s+)?{d}(?:\s+side)?\s+of", "adjacent", d)
        for d in ("north", "south", "east", "west", "left", "right")
    ),
    (rf"{_DIST}?in\s+front\s+of", "adjacent", "front"),
    (rf"{_DIST}?(?:behind|in\s+back\s+of|at\s+the\s+back\s+of)", "adjacent", "behind"),
    (rf"{_DIST}(?:away\s+)?from", "adjacent", None),
    (
        r"(?:right\s+)?next\s+to|beside|besides|alongside|close\s+to|near|by|against|at|to",
        "adjacent",
        None,
    ),
    (r"(?:a\s+bit\s+|a\s+little\s+)?(?:closer|nearer)(?:\s+to)?|(?:right\s+)?up\s+to", "closer", None),
    (
        rf"(?:(?:up\s+)?against|to|by|along|next\s+to|beside|near)\s+(?:the\s+|a\s+)?{_WALL_SIDE}"
        r"walls?",
        "wall",
        None,
    ),
    (
        rf"(?:into|in|to|in\s+to)\s+(?:the\s+|a\s+)?{_COMPASS}\s*corner(?:\s+of\s+the\s+room)?",
        "corner",
        None,
    ),
)
_FACING_TAIL = re.compile(
    r"\s+(?:facing|so\s+(?:that\s+)?it\s+faces|to\s+face|and\s+(?:face|turn)\s+it\s+(?:to|toward|towards|at))\s+(?P<face>.+)$"
)
_FACE_PATTERNS = (
    re.compile(
        r"^(?:face|turn|rotate|point|orient|angle|spin)\s+(?P<obj>.+?)\s+(?:so\s+(?:that\s+)?it\s+faces|"
        r"so\s+it\s+is\s+facing|to\s+face|towards|toward|facing|to|at)\s+(?P<ref>.+)$"
    ),
    re.compile(r"^(?:make|have|let)\s+(?P<obj>.+?)\s+face\s+(?P<ref>.+)$"),
    re.compile(r"^(?P<obj>.+?)\s+(?:should\s+)?(?:faces?|facing)\s+(?P<ref>.+)$"),
)
_CLAUSE_SPLIT = re.compile(r"\s*(?:,|;|\.(?=\s|$)|\band\s+then\b|\bthen\b|\band\b)\s*")
_WORLD_WORDS = ("north", "south", "east", "west")


def metres(text: str) -> float | None:
    """The first distance in `text` in metres ('50 cm' → 0.5, '2 feet' → 0.61), or None."""
    m = re.search(rf"({_NUMBER})\s*({_UNIT})\b", text)
    if not m:
        return None
    number, unit = m.group(1), m.group(2)
    value = {"a": 1.0, "one": 1.0, "two": 2.0, "three": 3.0, "half a": 0.5}.get(number)
    value = float(number) if value is None else value
    if unit.startswith("c"):
        value /= 100.0
    elif unit.startswith(("f",)):
        value *= 0.3048
    return value


@dataclass
class Clause:
    """One placement as written. relation: on | adjacent | closer | wall | corner | facing;
    walls: the world sides named for 'wall' / 'corner' (empty: the planner picks); ref may be
    empty for 'wall' / 'corner' or name an object the wall or corner should be near."""

    relation: str
    obj: str
    ref: str
    direction: str | None = None
    distance: float | None = None
    loose: bool = False  # "near": a larger default gap
    face: str | None = None
    text: str = ""  # the clause as written
    walls: tuple[str, ...] = ()


def _parse_placement(rest: str) -> Clause | None:
    padded = f" {rest} "
    best = None
    for pattern, relation, direction in _PREPOSITIONS:
        for m in re.finditer(rf"\s({pattern})\s", padded):
            start, end = m.start(1), m.end(1)
            if start <= 1:
                continue  # needs an object before it
            key = (start, -(end - start))
            if best is None or key < best[0]:
                best = (key, start, end, relation, direction, m.group(1))
            break
    if best is None:
        return None
    _, start, end, relation, direction, matched = best
    obj = clean_phrase(padded[:start])
    ref = padded[end:].strip()
    walls: tuple[str, ...] = ()
    if relation in ("wall", "corner"):
        walls = tuple(w for w in _WORLD_WORDS if w in matched)
        ref = re.sub(r"^(?:of\s+the\s+room\s*)?(?:(?:near|by|next\s+to|beside|closest\s+to|"
                     r"nearest(?:\s+to)?)\s+)?", "", ref)
    if not obj or (not ref and relation not in ("wall", "corner")):
        return None
    face = None
    m = _FACING_TAIL.search(" " + ref)
    if m:
        face = m.group("face").strip()
        ref = (" " + ref)[: m.start()].strip()
    return Clause(
        relation=relation,
        obj=obj,
        ref=clean_phrase(ref) if ref else "",
        direction=direction,
        distance=metres(matched),
        loose=matched.startswith(("near", "close")),
        face=face,
        walls=walls,
    )


def is_pronoun(phrase: str) -> bool:
    return clean_phrase(phrase) in PRONOUNS


def parse_clauses(text: str) -> tuple[list[Clause], list[str]]:
    """Explicit placement clauses in `text`, and the clauses that are not placements.

    Objects named without a place ("put the lamp and the chair next to the sofa", "take the box
    and put it on the desk") wait for the next placement, which a pronoun then stands for.
    """
    clauses: list[Clause] = []
    leftovers: list[str] = []
    pending: list[tuple[str, str]] = []  # (object phrase, clause as written) waiting for a place
    last_verb = None
    for raw in _CLAUSE_SPLIT.split(text.strip().lower()):
        part = _LEAD.sub("", raw.strip()).strip()
        if not part:
            continue
        face = next((p.match(part) for p in _FACE_PATTERNS if p.match(part)), None)
        if face and not _VERB.match(part):
            clauses.append(Clause("facing", clean_phrase(face.group("obj")),
                                  clean_phrase(face.group("ref")), text=raw.strip()))
            continue
        verb = _VERB.match(part)
        if verb is None and last_verb is not None:
            verb = _VERB.match(f"{last_verb} {part}")
        if verb is None:
            leftovers.append(raw.strip())
            continue
        last_verb = verb.group("verb")
        placement = _parse_placement(verb.group("rest"))
        if placement is None:
            rest = verb.group("rest")
            # "put the boxes away", "set up a workspace" are goals; "pick the box up" holds it.
            goal_words = re.search(r"\b(?:away|ready|for)\b", rest)
            loose = re.search(r"\b(?:up|out|down)\b", rest)
            if len(words(rest)) <= 5 and not goal_words and (last_verb in _HOLD_VERBS or not loose):
                pending.append((clean_phrase(rest), raw.strip()))
            else:
                leftovers.append(raw.strip())
            continue
        placement.text = raw.strip()
        for obj, _ in pending:
            clauses.append(Clause(**{**placement.__dict__, "obj": obj}))
        if not (pending and is_pronoun(placement.obj)):  # "... and put it on the desk"
            clauses.append(placement)
        pending = []
    leftovers.extend(raw for _, raw in pending)
    return clauses, leftovers
