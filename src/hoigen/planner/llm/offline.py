"""`--llm offline` (the default): a built-in planner that needs no server and no network.

It understands explicit placements ("put the lamp next to the sofa", "place the monitor on the
desk", "move the chair to the north of the table", "put the box 0.5 m east of the door", "push
the box into the corner", "slide the chair closer to the desk", "take the box and put it on the
shelf", "put both chairs at the table", "face the chair to the desk"; the clause grammar is
`hoigen.planner.llm.grammar`) and the everyday goals of `hoigen.planner.goals` ("set up a
workspace", "I want to do yoga in front of the TV", ...). Instructions are matched to goals, and
object mentions to scene objects, by exact and fuzzy word matches combined with cosine similarity
of the bundled all-MiniLM-L6-v2 sentence embeddings. It writes the same relation program an LLM
would; when an asked-for side is taken it uses a free one and says so in the program's notes.

In 'placements' mode it stands in for the paper's direct-position baseline (§6.1): it answers
like a naive LLM doing the coordinates in its head. It derives positions from the same relations
but with centre-to-centre offsets equal to the stated gap (ignoring the objects' own extents, so
neighbours may interpenetrate), puts an object 'on' a support at the support's default catalog
height (not its actual size), and rounds every yaw to the nearest 90°.
"""

from __future__ import annotations

import difflib
import functools
import math
import re

import numpy as np

from hoigen.conventions import LOCAL_DIRECTIONS, WORLD_DIRECTIONS, yaw_of_vector
from hoigen.errors import HoigenError, PlanError
from hoigen.planner.goals import (
    ADJECTIVES,
    DEFAULT_GAP_M,
    GOALS,
    NEXT_TO_GAP_M,
    SYNONYMS,
    Goal,
    GoalContext,
    ProgramBuilder,
    SceneIndex,
    Thing,
)
from hoigen.planner.llm.base import PlannerRequest
from hoigen.planner.llm.grammar import (
    DETERMINERS,
    PEOPLE,
    PRONOUNS,
    Clause,
    clean_phrase,
    parse_clauses,
    quantity,
    singular,
    words,
)
from hoigen.planner.relations import (
    POSITION_RELATIONS,
    WALL,
    Placement,
    PlacementProgram,
    RelationProgram,
    validate_program,
)

# Cosine similarity (plus keyword bonus) an instruction needs to count as one of the goals.
GOAL_THRESHOLD = 0.5
GOAL_KEYWORD_BONUS = 0.1
# Cosine similarity a phrase needs to name an object when no word of it matches.
OBJECT_THRESHOLD = 0.55
YAW_STEP_DEG = 90.0
# A plural noun fits an object when its head word is one of the object's words (score >= 2).
NOUN_FITS_SCORE = 2.0
NEAR_GAP_M = 0.3  # "near the sofa": a looser gap than "next to"
CLOSER_GAP_M = 0.1  # "closer to the desk": this gap, or half the present one if that is less

# --- the sentence-embedding model -----------------------------------------------------------------


def embed(texts: list[str]) -> np.ndarray:
    """Unit-length sentence embeddings (N, 384) of the bundled model (hoigen.data.text)."""
    from hoigen.data.text import embed_minilm

    try:
        return embed_minilm(texts)
    except HoigenError as e:
        raise PlanError(f"The offline planner needs the bundled text encoder: {e}") from None


@functools.lru_cache(maxsize=1)
def _goal_embeddings() -> tuple[np.ndarray, tuple[int, ...]]:
    texts, owner = [], []
    for i, goal in enumerate(GOALS):
        for text in goal.paraphrases:
            texts.append(text)
            owner.append(i)
    return embed(texts), tuple(owner)


def goal_scores(text: str) -> list[tuple[float, Goal]]:
    """(score, goal) for every goal, best first: best cosine over its paraphrases, plus a bonus
    when one of its keywords is in the text."""
    matrix, owner = _goal_embeddings()
    sims = matrix @ embed([text])[0]
    said = set(words(text))
    out = []
    for i, goal in enumerate(GOALS):
        best = max(float(s) for s, o in zip(sims, owner) if o == i)
        if said & set(goal.keywords):
            best += GOAL_KEYWORD_BONUS
        out.append((best, goal))
    out.sort(key=lambda pair: -pair[0])
    return out


# --- object mentions ------------------------------------------------------------------------------


def _vocabulary(thing: Thing) -> set[str]:
    vocab = set(words(thing.name)) | set(words(thing.category)) | set(words(thing.word))
    for phrase in SYNONYMS.get(thing.kind, ()):
        vocab |= set(words(phrase))
    for adjective, alternatives in ADJECTIVES.items():
        if adjective in vocab:
            vocab |= set(alternatives)
    return {singular(w) for w in vocab} | vocab


def _phrases(thing: Thing) -> list[str]:
    """Whole phrases that name `thing` in running text."""
    out = {" ".join(words(thing.name)), " ".join(words(thing.category)), thing.word}
    out |= set(SYNONYMS.get(thing.kind, ()))
    return sorted((p for p in out if p), key=len, reverse=True)


class Resolver:
    """Finds the scene object a phrase means: exact name, words of name/category/synonyms (with
    fuzzy spelling), then embedding similarity of the phrase to each object's name+category.
    A plural or quantified phrase ('the boxes', 'both chairs') means every object its noun fits.
    `last` holds what the latest phrase meant, for a following 'it' / 'them'."""

    def __init__(self, index: SceneIndex):
        self.index = index
        self.vocab = {t.name: _vocabulary(t) for t in index.things}
        self.last: list[Thing] = []

    def _word_score(self, thing: Thing, phrase_words: list[str]) -> float:
        if not phrase_words:
            return 0.0
        joined = " ".join(phrase_words)
        name = " ".join(words(thing.name))
        if joined == name or joined == thing.name.lower():
            return 10.0
        if len(joined) >= 3 and re.search(rf"\b{re.escape(joined)}\b", name):
            return 5.0
        vocab = self.vocab[thing.name]
        head = singular(phrase_words[-1])

        def known(word: str) -> bool:
            word = singular(word)
            return word in vocab or bool(difflib.get_close_matches(word, vocab, n=1, cutoff=0.85))

        if not known(head):
            return 0.0
        hits = sum(known(w) for w in phrase_words)
        return 2.0 + hits / len(phrase_words) + (0.5 if head in set(words(thing.name)) else 0.0)

    def _not_found(self, phrase: str) -> PlanError:
        names = ", ".join(t.name for t in self.index.things)
        return PlanError(
            f"The offline planner cannot find '{clean_phrase(phrase) or phrase}' in the scene; its "
            f"objects are {names}."
        )

    def _antecedent(self, phrase: str) -> list[Thing]:
        if not self.last:
            raise PlanError(
                f"The offline planner cannot tell what '{phrase}' refers to; name the object."
            )
        return self.last

    def resolve(self, phrase: str, mover: bool = False, exclude: tuple[str, ...] = ()) -> Thing:
        """The one object `phrase` names (movable ones first when `mover`)."""
        text = clean_phrase(phrase)
        if text in PRONOUNS:
            return self._antecedent(phrase)[0]
        phrase_words = [w for w in words(text) if w not in DETERMINERS]
        candidates = [t for t in self.index.things if t.name not in exclude]
        scored = [(self._word_score(t, phrase_words), t) for t in candidates]
        best = max((s for s, _ in scored), default=0.0)
        if best > 0:
            pool = [t for s, t in scored if s == best]
        else:
            pool = self._by_embedding(text, candidates)
        if not pool:
            raise self._not_found(phrase)
        if mover:
            pool.sort(key=lambda t: (t.static, t.index))
        self.last = [pool[0]]
        return pool[0]

    def resolve_movers(self, phrase: str) -> list[Thing]:
        """The objects a mover phrase names: one, or every movable object its plural noun fits
        ('the boxes', 'all the chairs'), in scene order; 'it' / 'them': the previous phrase's."""
        if clean_phrase(phrase) in PRONOUNS:
            return self._antecedent(phrase)
        asked = quantity(phrase)
        if not asked.plural:
            return [self.resolve(phrase, mover=True)]
        fits = [t for t in self.index.things
                if not t.static and self._word_score(t, asked.words) >= NOUN_FITS_SCORE]
        if not fits:
            raise self._not_found(phrase)
        self.last = fits
        return fits

    def _by_embedding(self, text: str, candidates: list[Thing]) -> list[Thing]:
        if not text or not candidates:
            return []
        vectors = embed([text] + [t.label() for t in candidates])
        sims = vectors[1:] @ vectors[0]
        best = int(np.argmax(sims))
        return [candidates[best]] if sims[best] >= OBJECT_THRESHOLD else []

    def mentions(self, text: str) -> list[Thing]:
        """Scene objects that `text` names, in the order they are first mentioned."""
        lowered = " " + " ".join(words(text)) + " "
        found = []
        for t in self.index.things:
            positions = []
            for phrase in _phrases(t):
                m = re.search(rf"\b{re.escape(phrase)}(?:s|es)?\b", lowered)
                if m:
                    positions.append(m.start())
            if positions:
                found.append((min(positions), t.index, t))
        return [t for _, _, t in sorted(found, key=lambda x: (x[0], x[1]))]


# --- explicit placements --------------------------------------------------------------------------


def _clause_objects(clause: Clause, resolver: Resolver) -> tuple[list[Thing], Thing | None]:
    """The objects a clause moves and its reference (None for a wall or corner that names none);
    'both' / 'two' keep the movers nearest the reference."""
    movers = resolver.resolve_movers(clause.obj)
    ref = None
    if clause.ref or clause.relation not in ("wall", "corner"):
        exclude = (movers[0].name,) if len(movers) == 1 else ()
        ref = resolver.resolve(clause.ref, exclude=exclude)
        movers = [t for t in movers if t.name != ref.name]
    count = quantity(clause.obj).count
    if count is not None and len(movers) > count:
        origin = ref.xy if ref is not None else resolver.index.human_xy
        nearest = sorted(movers, key=lambda t: float(np.linalg.norm(t.xy - origin)))[:count]
        movers = [t for t in movers if t in nearest]
    return movers, ref


def _place(c: Clause, obj: Thing, ref: Thing | None, builder: ProgramBuilder) -> str:
    """Add the relations that put `obj` where clause `c` says; returns a note for the reasoning."""
    if c.relation == "on":
        builder.on(obj.name, ref.name)
        return f"'{obj.name}' goes on '{ref.name}'"
    if c.relation in ("wall", "corner"):
        walls = builder.against_walls(obj.name, c.walls, corner=c.relation == "corner",
                                      near=None if ref is None else ref.name)
        where = " and ".join(walls)
        return f"'{obj.name}' goes " + (f"into the {'-'.join(walls)} corner" if len(walls) > 1
                                        else f"against the {where} wall")
    if c.relation == "facing":
        builder.facing(obj.name, ref.name)
        return f"'{obj.name}' turns to face '{ref.name}'"
    if c.relation == "closer":
        side, gap_now = builder.side_of(obj.name, ref.name)
        gap = min(CLOSER_GAP_M, 0.5 * gap_now)
        side = builder.adjacent_or_other_side(obj.name, ref.name, side, gap)
        return f"'{obj.name}' goes closer to '{ref.name}', {gap:g} m from its {side}"
    gap = c.distance if c.distance is not None else (DEFAULT_GAP_M if c.direction else NEXT_TO_GAP_M)
    if c.loose and c.distance is None:
        gap = NEAR_GAP_M
    if c.direction is not None:
        side = builder.adjacent_or_other_side(obj.name, ref.name, c.direction, gap)
        return f"'{obj.name}' goes {gap:g} m {side} of '{ref.name}'"
    sides = ("right", "left", "front", "behind")
    side = builder.try_adjacent(
        obj.name, ref.name, sides, (gap, gap + 0.2, gap + 0.5), closest_first=True
    )
    if side is None:
        builder.adjacent(obj.name, ref.name, sides[0], gap)
        side = sides[0]
    return f"'{obj.name}' goes next to '{ref.name}' at its {side}"


def _apply_clauses(
    clauses: list[Clause], resolver: Resolver, builder: ProgramBuilder
) -> tuple[list[str], list[tuple[Clause, PlanError]]]:
    """Add the relations of each clause; returns notes for the reasoning, and the clauses whose
    objects are not in the scene (with the error), which may still be a goal ("get me to the door")."""
    notes = []
    unresolved = []
    for c in clauses:
        try:
            objs, ref = _clause_objects(c, resolver)
        except PlanError as err:
            if clean_phrase(c.obj) not in PEOPLE:
                raise
            unresolved.append((c, err))  # "get me to the door" is a goal, not a placement
            continue
        for obj in objs:
            notes.append(_place(c, obj, ref, builder))
            if c.face is not None:
                target = resolver.resolve(c.face, exclude=(obj.name,))
                builder.facing(obj.name, target.name)
                notes.append(f"'{obj.name}' faces '{target.name}'")
        resolver.last = objs  # "... and face it to the desk": "it" is what was moved
    return notes, unresolved


# --- the planner ----------------------------------------------------------------------------------


def known_goals() -> str:
    return "; ".join(g.summary for g in GOALS)


def _not_understood(instruction: str) -> PlanError:
    return PlanError(
        f"The offline planner does not understand '{instruction.strip()}'; it knows explicit "
        "placements ('put the lamp next to the sofa', 'face the chair to the desk') and these "
        f"goals: {known_goals()}. For anything else use an LLM, e.g. --llm openai:MODEL."
    )


def plan_offline(scene, instruction: str) -> RelationProgram:
    """The relation program for `instruction` in `scene`; PlanError when it is not understood or
    cannot be done (the message says why)."""
    if not instruction or not instruction.strip():
        raise PlanError(
            "The instruction is empty; say what should happen, e.g. 'set up a workspace'."
        )
    index = SceneIndex(scene)
    builder = ProgramBuilder(index)
    resolver = Resolver(index)
    clauses, leftovers = parse_clauses(instruction)
    reasons, unresolved = _apply_clauses(clauses, resolver, builder)
    leftovers += [c.text for c, _ in unresolved]
    rest = " ".join(leftovers).strip()
    if rest:
        score, goal = goal_scores(rest)[0]
        if score < GOAL_THRESHOLD:
            if unresolved:
                raise unresolved[0][1]
            raise _not_understood(rest if builder.relations else instruction)
        ctx = GoalContext(index, builder, resolver.mentions(rest), rest)
        reasons.insert(0, goal.build(ctx))
    if not builder.relations:
        raise _not_understood(instruction)
    reasoning = "; ".join(r.rstrip(".") for r in reasons) + "."
    program = builder.program(reasoning[0].upper() + reasoning[1:])
    errors = validate_program(program, scene)
    if errors:
        raise PlanError(
            f"The offline planner cannot do '{instruction.strip()}': " + " ".join(errors)
        )
    return program


def _round_yaw(yaw_deg: float) -> float:
    return float((round(yaw_deg / YAW_STEP_DEG) * YAW_STEP_DEG) % 360.0)


def naive_placements(program: RelationProgram, scene) -> PlacementProgram:
    """The direct-position baseline's answer for the same relations, computed the naive way (see
    the module docstring): centre offsets = gap, catalog-default top heights, yaw to 90°."""
    from hoigen.planner.solver import wall_gaps
    from hoigen.scene.catalog import CATEGORIES

    index = SceneIndex(scene)
    xyz = {t.name: t.position.astype(float).copy() for t in index.things}
    yaw = {t.name: t.yaw_deg for t in index.things}
    # Walls last, so that a wall slides an object from where its other relations put it.
    position_rel = sorted(
        (r for r in program.relations if r.relation in POSITION_RELATIONS),
        key=lambda r: r.relation == "against",
    )
    movers = list(dict.fromkeys(r.object for r in program.relations))
    done: set[str] = {WALL} | {
        t.name for t in index.things if t.name not in {r.object for r in position_rel}
    }
    pending = list(position_rel)
    while pending:
        ready = [r for r in pending if r.reference in done]
        if not ready:  # a cycle: validation rejects these before we get here
            ready = pending[:1]
        for rel in ready:
            ref = rel.reference
            if rel.relation == "against":  # the centre, not the footprint, goes to the gap
                d = np.array(WORLD_DIRECTIONS[rel.direction], dtype=float)
                centre = xyz[rel.object][:2]
                reach = float(wall_gaps(index.room, centre[None, None], d)[0])
                x, y = centre + d * (reach - float(rel.distance or 0.0))
                xyz[rel.object] = np.array([x, y, 0.0])
            elif rel.relation == "on":
                category = index[ref].category
                cat = CATEGORIES.get(category)
                if cat is not None and cat.support_top is not None:
                    height = cat.support_top.height_m
                else:
                    height = (index[ref].top_z or 0.0) - float(index[ref].position[2])
                xyz[rel.object] = np.array([xyz[ref][0], xyz[ref][1], xyz[ref][2] + height])
            else:
                if rel.direction in WORLD_DIRECTIONS:
                    d = np.array(WORLD_DIRECTIONS[rel.direction])
                else:
                    lx, ly = LOCAL_DIRECTIONS[rel.direction]
                    a = math.radians(yaw[ref])
                    d = np.array(
                        [math.cos(a) * lx - math.sin(a) * ly, math.sin(a) * lx + math.cos(a) * ly]
                    )
                x, y = xyz[ref][:2] + d * float(rel.distance or 0.0)
                xyz[rel.object] = np.array([x, y, 0.0])
            done.add(rel.object)
            pending.remove(rel)
    for rel in program.relations:
        if rel.relation == "facing":
            v = xyz[rel.reference][:2] - xyz[rel.object][:2]
            if np.linalg.norm(v) > 1e-9:
                yaw[rel.object] = float(math.degrees(yaw_of_vector(v)))
    placements = [
        Placement(
            object=name,
            position=tuple(round(float(v), 3) for v in xyz[name]),
            yaw=_round_yaw(yaw[name]),
        )
        for name in movers
    ]
    return PlacementProgram(
        reasoning=program.reasoning + " Positions worked out directly from the layout.",
        placements=placements,
        plan=list(program.plan),
    )


class OfflineBackend:
    """The built-in planner as an LLMBackend (`model` is None)."""

    name = "offline"
    model: str | None = None
    revises = False  # deterministic: the same instruction always gets the same program

    @property
    def meta(self) -> dict:
        return {"backend": self.name, "model": None}

    def propose(self, request: PlannerRequest, feedback: list[str]) -> str:
        program = plan_offline(request.scene, request.instruction)
        if request.mode == "placements":
            return naive_placements(program, request.scene).model_dump_json()
        return program.model_dump_json()

    def __repr__(self) -> str:
        return "OfflineBackend()"


__all__ = [
    "OfflineBackend",
    "plan_offline",
    "naive_placements",
    "parse_clauses",
    "goal_scores",
    "known_goals",
    "embed",
]
