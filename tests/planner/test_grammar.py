"""The offline planner's clause grammar on what people write: particles glued to nouns, everyday
verbs, 'closer to', walls and corners, pronouns after 'take X and ...', plurals and quantifiers."""

from __future__ import annotations

import pytest

from hoigen.planner.llm.grammar import clean_phrase, parse_clauses, quantity


def only(text: str):
    clauses, rest = parse_clauses(text)
    assert rest == [] and len(clauses) == 1, (clauses, rest)
    return clauses[0]


@pytest.mark.parametrize("text, obj, relation, ref", [
    ("push the big box over to the shelf", "big box", "adjacent", "shelf"),
    ("bring the chair back over to the desk", "chair", "adjacent", "desk"),
    ("slide the lamp a bit closer to the sofa", "lamp", "closer", "sofa"),
    ("move the chair closer to the desk", "chair", "closer", "desk"),
    ("drag the trash can right up to the sideboard", "trash can", "closer", "sideboard"),
    ("shove the crate next to the door", "crate", "adjacent", "door"),
    ("put the box back on the shelf", "box", "on", "shelf"),
])
def test_particles_stay_out_of_the_object_phrase(text, obj, relation, ref):
    c = only(text)
    assert (c.obj, c.relation, c.ref) == (obj, relation, ref)


@pytest.mark.parametrize("text, relation, walls, ref", [
    ("push the box against the wall", "wall", (), ""),
    ("move the box against the north wall", "wall", ("north",), ""),
    ("slide the sofa to the western wall", "wall", ("west",), ""),
    ("drag the box into the corner", "corner", (), ""),
    ("put the lamp in the north-east corner of the room", "corner", ("north", "east"), ""),
    ("push the bin into the corner by the door", "corner", (), "door"),
])
def test_walls_and_corners(text, relation, walls, ref):
    c = only(text)
    assert (c.relation, c.walls, c.ref) == (relation, walls, ref)


def test_an_object_against_another_object_is_still_adjacent():
    c = only("push the box against the desk")
    assert (c.relation, c.ref) == ("adjacent", "desk")


@pytest.mark.parametrize("text, movers", [
    ("take the file box and put it on the desk", ["file box"]),
    ("pick up the monitor and put it on the desk", ["monitor"]),
    ("pick the monitor up and place it on the desk", ["monitor"]),
    ("grab both chairs and put them next to the table", ["both chairs"]),
    ("put the lamp and the chair next to the sofa", ["lamp", "chair"]),
])
def test_a_pronoun_stands_for_the_objects_taken_before(text, movers):
    clauses, rest = parse_clauses(text)
    assert rest == [] and [c.obj for c in clauses] == movers


def test_goals_are_left_for_the_goal_library():
    for text in ("put the boxes away", "set up a workspace", "take the box away"):
        clauses, rest = parse_clauses(text)
        assert clauses == [] and rest == [text]


@pytest.mark.parametrize("phrase, words, count, plural", [
    ("the chair", ["chair"], 1, False),
    ("both chairs", ["chairs"], 2, True),
    ("all the boxes", ["boxes"], None, True),
    ("all of the boxes", ["boxes"], None, True),
    ("the boxes", ["boxes"], None, True),
    ("the two chairs", ["chairs"], 2, True),
    ("the big box over", ["big", "box"], 1, False),
])
def test_quantities(phrase, words, count, plural):
    q = quantity(phrase)
    assert (q.words, q.count, q.plural) == (words, count, plural)


def test_clean_phrase():
    assert clean_phrase("the big box over") == "big box"
    assert clean_phrase("up the monitor") == "monitor"
    assert clean_phrase("the lamp please") == "lamp"
