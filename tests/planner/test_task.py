"""Task parsing: the phrase table, structured tasks, and what a rejection reports."""

from __future__ import annotations

import pytest

from model.taxonomy.taxonomy import load_taxonomy, parse_taxonomy
from planner import Task, TaskParseError, parse_task
from planner.task import inflections, tokenize

TAX = load_taxonomy()

ACCEPTED = [
    ("fetch a chair to drag", "chair", "dragged"),
    ("bring me something to dry the wet floor", "fabric", "wet_surface"),
    ("I need a container to throw away garbage", "container_solids", "garbage"),
    ("get a cup for hot tea", "container_liquids", "hot_liquids"),
    ("a container for hot tea", "container_liquids", "hot_liquids"),
    ("Drag a chair over here", "chair", "dragged"),
    ("I want to be dragging a chair", "chair", "dragged"),
    ("find a chair I can pull along", "chair", "dragged"),
    ("a chair that I can carry to the kitchen", "chair", "carried"),
    ("CARRIED CHAIRS", "chair", "carried"),
    ("bring a stool to stand on", "chair", "stepped"),
    ("I need something to step on to reach the top shelf", "chair", "stepped"),
    ("a chair to change a light bulb", "chair", "stepped"),
    ("something to sit on that I can lift", "chair", "carried"),
    ("get me a towel to wipe the spill", "fabric", "wet_surface"),
    ("I need a cloth to mop up the water", "fabric", "wet_surface"),
    ("something to soak up the spill", "fabric", "wet_surface"),
    ("a rug to cover the floor", "fabric", "floor"),
    ("find a blanket to drape over the sofa", "fabric", "furniture"),
    ("a sheet to protect the furniture", "fabric", "furniture"),
    ("a box to store food", "container_solids", "food"),
    ("a container for leftovers", "container_solids", "food"),
    ("a basket for dirty clothes", "container_solids", "clothes"),
    ("put the laundry in a bin", "container_solids", "clothes"),
    ("a bin for the trash", "container_solids", "garbage"),
    ("somewhere to dispose of waste", "container_solids", "garbage"),
    ("bring a box, I'm throwing away rubbish", "container_solids", "garbage"),
    ("a mug for coffee", "container_liquids", "hot_liquids"),
    ("a cup for hot chocolate", "container_liquids", "hot_liquids"),
    ("a flask of soup", "container_liquids", "hot_liquids"),
    ("a glass of cold water", "container_liquids", "cold_liquids"),
    ("a bottle for juice", "container_liquids", "cold_liquids"),
    ("a pitcher of milk", "container_liquids", "cold_liquids"),
    ("something to drink from for iced tea?", "container_liquids", "cold_liquids"),
    ("a jug for the soap", "container_liquids", "non_drinkable"),
    ("a bottle of shampoo", "container_liquids", "non_drinkable"),
    ("a container for detergent", "container_liquids", "non_drinkable"),
    ("a container for liquid, for bleach", "container_liquids", "non_drinkable"),
]

REJECTED = [
    ("get a container", "no affordance"),
    ("fetch a chair", "no affordance"),
    ("get a towel", "no affordance"),
    ("something to drink from", "no affordance"),
    ("something to carry groceries", "ambiguous between categories"),
    ("a chair and a towel to dry", "different categories"),
    ("a chair to dry the floor", "do not belong"),
    ("a mug to store food", "do not belong"),
    ("a box for hot tea", "do not belong"),
    ("a cup for tea or juice", "more than one affordance"),
    ("a chair to drag and to carry", "more than one affordance"),
    ("hello", "no known object"),
    ("bring something", "no known object"),
    ("find a lamp to read", "no known object"),
    ("dragon", "no known object"),
    ("", "empty"),
    ("   ", "empty"),
    # text the parser cannot read faithfully: never planned as the positive task
    ("I don't want a chair to drag", "cannot read negated tasks"),
    ("never fetch a chair to drag", "cannot read negated tasks"),
    ("a mug that is not for hot tea", "cannot read negated tasks"),
    ("a chair, but not one to drag", "cannot read negated tasks"),
    ("fetch a chair without dragging it", "cannot read negated tasks"),
    ("no chair to drag", "cannot read negated tasks"),
    ("a cup for anything except hot tea", "cannot read negated tasks"),
    ("椅子を持ってきて", "letters outside a-z"),
    ("une chaise à traîner", "letters outside a-z"),
    ("ein Stuhl zum Ziehen für mich", "letters outside a-z"),
    ("???", "no known object"),
]


def test_table_sizes() -> None:
    assert len(ACCEPTED) + len(REJECTED) >= 40
    assert len(REJECTED) >= 10


@pytest.mark.parametrize(("text", "category", "affordance"), ACCEPTED)
def test_phrase_resolves(text: str, category: str, affordance: str) -> None:
    assert parse_task(text, TAX) == Task(category, affordance, text)


@pytest.mark.parametrize(("text", "why"), REJECTED)
def test_phrase_rejected(text: str, why: str) -> None:
    with pytest.raises(TaskParseError) as info:
        parse_task(text, TAX)
    assert why in info.value.reason


def test_rejection_reports_understood_and_supported() -> None:
    with pytest.raises(TaskParseError) as info:
        parse_task("get a container", TAX)
    err = info.value
    assert err.understood["candidate_categories"] == ["container_solids", "container_liquids"]
    assert [n["text"] for n in err.understood["nouns"]] == ["container"]
    assert err.understood["affordances"] == []
    assert set(err.supported) == set(TAX.categories)
    for name, cat in TAX.categories.items():
        assert list(err.supported[name]) == list(cat.affordances)
        assert all(err.supported[name][a] for a in cat.affordances)
    assert "hot_liquids" in str(err) and "'drag'" in str(err)


def test_phrase_in_two_categories_needs_a_noun() -> None:
    data = {
        "classes": ["chair", "fabric"],
        "structural_labels": ["room", "building"],
        "categories": {
            "chair": {
                "classes": ["chair"],
                "affordances": ["moved", "sat"],
                "nouns": ["chair"],
                "phrases": {"moved": ["move it"], "sat": ["sit"]},
            },
            "fabric": {
                "classes": ["fabric"],
                "affordances": ["moved", "worn"],
                "nouns": ["towel"],
                "phrases": {"moved": ["move it"], "worn": ["wear"]},
            },
        },
    }
    tax = parse_taxonomy(data)
    with pytest.raises(TaskParseError) as info:
        parse_task("something so I can move it", tax)
    assert "ambiguous between categories" in info.value.reason
    assert {a["category"] for a in info.value.understood["affordances"]} == {"chair", "fabric"}
    assert parse_task("a towel so I can move it", tax) == Task(
        "fabric", "moved", "a towel so I can move it"
    )


def test_longest_phrase_wins() -> None:
    # "container for liquid" (3 words, liquids) beats "container" (both) and "iced tea" beats "tea".
    err_free = parse_task("a container for liquid for iced tea", TAX)
    assert (err_free.category, err_free.affordance) == ("container_liquids", "cold_liquids")


@pytest.mark.parametrize(
    ("word", "form"),
    [
        ("drag", "dragging"),
        ("drag", "dragged"),
        ("drag", "drags"),
        ("dry", "dried"),
        ("dry", "drying"),
        ("store", "storing"),
        ("store", "stored"),
        ("box", "boxes"),
        ("step", "stepped"),
        ("carry", "carries"),
    ],
)
def test_inflections(word: str, form: str) -> None:
    assert form in inflections(word)


def test_inflections_do_not_conflate_cloth_and_clothes() -> None:
    assert "clothes" not in inflections("cloth")
    assert tokenize("Hot-tea, please!") == ("hot", "tea", "please")


def test_structured_task_accepted() -> None:
    assert parse_task({"category": "chair", "affordance": "dragged"}, TAX) == Task(
        "chair", "dragged", None
    )


@pytest.mark.parametrize(
    ("task", "fragment"),
    [
        ({"category": "lamp", "affordance": "dragged"}, "category 'lamp'"),
        ({"category": "chair", "affordance": "hot_liquids"}, "affordance 'hot_liquids'"),
        ({"category": "chair"}, "affordance None"),
        ({"category": "chair", "affordance": "dragged", "colour": "red"}, "colour"),
    ],
)
def test_structured_task_rejected(task: dict[str, str], fragment: str) -> None:
    with pytest.raises(TaskParseError) as info:
        parse_task(task, TAX)
    assert fragment in info.value.reason


def test_non_text_task_rejected() -> None:
    with pytest.raises(TaskParseError, match="must be text"):
        parse_task(42, TAX)  # type: ignore[arg-type]


def test_a_negation_inside_a_phrase_is_the_phrase() -> None:
    """ "not for drinking" is itself a non_drinkable phrase: only a negation outside every
    matched phrase makes a task unreadable."""
    assert parse_task("a bottle not for drinking", TAX).affordance == "non_drinkable"


@pytest.mark.parametrize(
    ("text", "word"),
    [("I don't want a chair to drag", "don't"), ("a mug that is not for hot tea", "not")],
)
def test_not_understood_names_the_word(text: str, word: str) -> None:
    with pytest.raises(TaskParseError) as info:
        parse_task(text, TAX)
    assert info.value.understood["not_understood"] == [word]
    assert "not understood" in info.value.reason
    assert set(info.value.supported) == set(TAX.categories)


def test_a_task_in_another_script_is_not_understood_rather_than_empty() -> None:
    with pytest.raises(TaskParseError) as info:
        parse_task("椅子を持ってきて", TAX)
    assert "empty" not in info.value.reason
    assert info.value.understood["not_understood"] == ["椅子を持ってきて"]


@pytest.mark.parametrize(
    ("text", "category", "affordance"),
    [
        ("chair:stepped", "chair", "stepped"),
        ("towel:wet_surface", "fabric", "wet_surface"),
        ("fabric:floor", "fabric", "floor"),
        ("Mug:Hot_Liquids", "container_liquids", "hot_liquids"),
        ("container_liquids:non_drinkable", "container_liquids", "non_drinkable"),
        ("box:clothes", "container_solids", "clothes"),
    ],
)
def test_name_affordance_pairs_are_tasks(text: str, category: str, affordance: str) -> None:
    assert parse_task(text, TAX) == Task(category, affordance, text)


def test_a_pair_with_a_foreign_affordance_names_the_right_ones() -> None:
    with pytest.raises(TaskParseError) as info:
        parse_task("chair:wet_surface", TAX)
    assert "'wet_surface' is not an affordance of 'chair'" in str(info.value)
    assert "dragged, carried, stepped" in str(info.value)
    assert info.value.understood["candidate_categories"] == ["chair"]


@pytest.mark.parametrize(
    ("text", "affordance"),
    [
        ("a towel for a wet surface", "wet_surface"),
        ("a container for non drinkable liquids", "non_drinkable"),
        ("a mug for hot liquids", "hot_liquids"),
    ],
)
def test_an_affordance_name_is_a_phrase(text: str, affordance: str) -> None:
    assert parse_task(text, TAX).affordance == affordance


def test_text_with_a_colon_and_spaces_is_read_as_text() -> None:
    assert parse_task("fetch a chair: to drag", TAX) == Task(
        "chair", "dragged", "fetch a chair: to drag"
    )
