"""Task parsing: free text or {"category", "affordance"} → a validated `Task`."""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from model.taxonomy.taxonomy import Taxonomy
from planner.errors import TaskParseError

_TOKEN = re.compile(r"[a-z0-9]+")
_VOWELS = frozenset("aeiou")
# Tokens that negate what follows (or precede it: "a chair, not to drag"). "n't" splits into a
# token ending in "n" and "t" (don't → don, t), caught in `_negations`.
_NEGATIONS = frozenset(
    [
        "not",
        "no",
        "never",
        "none",
        "nothing",
        "nobody",
        "nowhere",
        "neither",
        "nor",
        "without",
        "except",
        "unless",
        "non",
        "cannot",
        "dont",
        "doesnt",
        "didnt",
        "isnt",
        "arent",
        "wasnt",
        "werent",
        "wont",
        "cant",
        "couldnt",
        "shouldnt",
        "wouldnt",
        "mustnt",
        "avoid",
        "avoiding",
        "exclude",
        "excluding",
        "instead",
    ]
)


@dataclass(frozen=True, slots=True)
class Task:
    """What to look for: an affordance of a category. `text` is the free-text form, if any."""

    category: str
    affordance: str
    text: str | None = None

    def to_dict(self) -> dict[str, str]:
        out = {"category": self.category, "affordance": self.affordance}
        if self.text is not None:
            out["text"] = self.text
        return out


def tokenize(text: str) -> tuple[str, ...]:
    """Lower-case alphanumeric tokens: "Get a cup, for hot-tea!" → (get, a, cup, for, hot, tea)."""
    return tuple(_TOKEN.findall(text.lower()))


def _short_cvc(word: str) -> bool:
    """Consonant-vowel-consonant ending of a one-syllable word: drag, step, mop (but not dry)."""
    return (
        len(word) >= 3
        and word[-1] not in _VOWELS
        and word[-1] not in "wxy"
        and word[-2] in _VOWELS
        and word[-3] not in _VOWELS
        and sum(c in _VOWELS for c in word) == 1
    )


@lru_cache(maxsize=4096)
def inflections(word: str) -> frozenset[str]:
    """The word and its regular plural, past and -ing forms (no irregulars)."""
    forms = {word}
    if len(word) < 2:
        return frozenset(forms)
    consonant_y = word.endswith("y") and word[-2] not in _VOWELS
    if consonant_y:
        forms |= {word[:-1] + "ies", word[:-1] + "ied", word + "ing"}
    elif word.endswith(("s", "x", "z", "ch", "sh", "o")):
        forms |= {word + "es", word + "ed", word + "ing"}
    elif word.endswith("ie"):
        forms |= {word + "s", word + "d", word[:-2] + "ying"}
    elif word.endswith("e"):
        forms |= {word + "s", word + "d"}
        forms.add(word + "ing" if word.endswith("ee") else word[:-1] + "ing")
    else:
        forms |= {word + "s", word + "ed", word + "ing"}
        if _short_cvc(word):
            forms |= {word + word[-1] + "ed", word + word[-1] + "ing"}
    return frozenset(forms)


@dataclass(frozen=True, slots=True)
class _Pattern:
    """A word sequence and what it means: (category, affordance) pairs, affordance None for nouns."""

    words: tuple[str, ...]
    phrase: str
    meanings: tuple[tuple[str, str | None], ...]


@lru_cache(maxsize=8)
def _patterns(taxonomy: Taxonomy) -> tuple[_Pattern, ...]:
    """Every distinct noun or phrase with all its meanings, longest first, then taxonomy order."""
    meanings: dict[tuple[str, ...], list[tuple[str, str | None]]] = {}
    text: dict[tuple[str, ...], str] = {}
    for cat in taxonomy.categories.values():
        entries: list[tuple[str, str | None]] = [(n, None) for n in cat.nouns]
        entries += [(p, a) for a, ps in cat.phrases.items() for p in ps]
        # The affordance's own name is a phrase too ("wet_surface" reads "wet surface").
        entries += [(a.replace("_", " "), a) for a in cat.affordances]
        for phrase, aff in entries:
            words = tokenize(phrase)
            if not words:
                continue
            text.setdefault(words, phrase)
            if (cat.name, aff) not in meanings.setdefault(words, []):
                meanings[words].append((cat.name, aff))
    pats = [_Pattern(w, text[w], tuple(m)) for w, m in meanings.items()]
    return tuple(sorted(pats, key=lambda p: -len(p.words)))


def _matches_at(tokens: tuple[str, ...], start: int, words: tuple[str, ...]) -> bool:
    if start + len(words) > len(tokens):
        return False
    return all(tokens[start + j] in inflections(w) for j, w in enumerate(words))


def _shown(text: str, limit: int = 80) -> str:
    """`text` quoted for a message, cut at `limit` characters."""
    return repr(text if len(text) <= limit else text[:limit] + "...")


def supported_tasks(taxonomy: Taxonomy) -> dict[str, dict[str, list[str]]]:
    """{category: {affordance: [example phrases]}} from the taxonomy."""
    return {
        c.name: {a: list(c.phrases.get(a, ())) for a in c.affordances}
        for c in taxonomy.categories.values()
    }


def parse_task(task: str | Mapping[str, str], taxonomy: Taxonomy) -> Task:
    """Resolve free text or a {"category", "affordance"} mapping to exactly one `Task`."""
    if isinstance(task, str):
        pair = _parse_pair(task, taxonomy)
        return pair if pair is not None else _parse_text(task, taxonomy)
    if isinstance(task, Mapping):
        return _parse_structured(task, taxonomy)
    raise TaskParseError(
        f"task must be text or an object with 'category' and 'affordance', "
        f"got {type(task).__name__}",
        {},
        supported_tasks(taxonomy),
    )


def _parse_pair(text: str, taxonomy: Taxonomy) -> Task | None:
    """`name:affordance` (a category, one of its classes or nouns, then one of its affordances,
    no spaces) → its Task; None when `text` is not of that form, so it is read as free text."""
    head, sep, tail = text.strip().partition(":")
    if not sep or any(ch.isspace() for ch in text.strip()):
        return None
    name, affordance = head.lower(), tail.lower()
    named = [
        c
        for c in taxonomy.categories.values()
        if name == c.name or name in c.classes or name in c.nouns
    ]
    if not named:
        return None
    fits = [c for c in named if affordance in c.affordances]
    if len(fits) == 1:
        return Task(fits[0].name, affordance, text)
    understood = {
        "text": text,
        "nouns": [{"text": name, "categories": [c.name for c in named]}],
        "affordances": [],
        "candidate_categories": [c.name for c in named],
    }
    listed = "; ".join(f"{c.name}: {', '.join(c.affordances)}" for c in named)
    raise TaskParseError(
        f"task {_shown(text)}: {_shown(tail)} is not an affordance of {name!r} ({listed})",
        understood,
        supported_tasks(taxonomy),
    )


def _parse_structured(task: Mapping[str, Any], taxonomy: Taxonomy) -> Task:
    supported = supported_tasks(taxonomy)
    problems: list[str] = []
    extra = sorted(str(k) for k in task if k not in ("category", "affordance"))
    if extra:
        problems.append(f"unknown field(s) {extra}; expected 'category' and 'affordance'")
    category, affordance = task.get("category"), task.get("affordance")
    understood: dict[str, Any] = {"category": None, "affordance": None}
    if not isinstance(category, str) or category not in taxonomy.categories:
        problems.append(f"category {category!r} is not one of {sorted(taxonomy.categories)}")
    else:
        understood["category"] = category
        affs = taxonomy.categories[category].affordances
        if not isinstance(affordance, str) or affordance not in affs:
            problems.append(
                f"affordance {affordance!r} is not one of the {category} affordances {list(affs)}"
            )
        else:
            understood["affordance"] = affordance
    if problems:
        raise TaskParseError(
            "invalid structured task: " + "; ".join(problems), understood, supported
        )
    assert isinstance(category, str) and isinstance(affordance, str)
    return Task(category, affordance, None)


def _negations(tokens: tuple[str, ...], taken: list[bool]) -> list[str]:
    """The negating words among the tokens no phrase matched ("don't" as written back)."""
    found = []
    for i, tok in enumerate(tokens):
        if taken[i]:
            continue
        if tok in _NEGATIONS:
            found.append(tok)
        elif tok == "t" and i > 0 and tokens[i - 1].endswith("n"):
            found.append(f"{tokens[i - 1]}'t")
    return found


def _parse_text(text: str, taxonomy: Taxonomy) -> Task:
    supported = supported_tasks(taxonomy)
    tokens = tokenize(text)
    taken = [False] * len(tokens)
    nouns: list[dict[str, Any]] = []
    affordances: list[dict[str, Any]] = []
    for pat in _patterns(taxonomy):
        n = len(pat.words)
        for start in range(len(tokens) - n + 1):
            if any(taken[start : start + n]) or not _matches_at(tokens, start, pat.words):
                continue
            for j in range(start, start + n):
                taken[j] = True
            span = " ".join(tokens[start : start + n])
            named = [c for c, a in pat.meanings if a is None]
            if named:
                nouns.append({"text": span, "categories": named})
            affordances.extend(
                {"text": span, "category": c, "affordance": a}
                for c, a in pat.meanings
                if a is not None
            )
    candidates = list(taxonomy.categories)
    for noun in nouns:
        candidates = [c for c in candidates if c in noun["categories"]]
    pairs = sorted(
        {(a["category"], a["affordance"]) for a in affordances if a["category"] in candidates},
        key=lambda p: (list(taxonomy.categories).index(p[0]), p[1]),
    )
    understood: dict[str, Any] = {
        "text": text,
        "nouns": nouns,
        "affordances": affordances,
        "candidate_categories": candidates if nouns else [],
    }

    def reject(reason: str) -> TaskParseError:
        return TaskParseError(reason, understood, supported)

    if not text.strip():
        raise reject("task text is empty")
    # words holding letters outside a-z (other languages, other scripts)
    foreign = [w for w in text.split() if any(c.isalpha() and not c.isascii() for c in w)]
    if foreign:
        understood["not_understood"] = foreign[:20]
        raise reject(
            f"task {_shown(text)} is not understood: {_shown(foreign[0])} has letters outside "
            "a-z, and the task vocabulary is English; write the task in English or give "
            "{category, affordance}"
        )
    negated = _negations(tokens, taken)
    if negated:
        understood["not_understood"] = negated
        raise reject(
            f"task {_shown(text)} is not understood: it says {_shown(negated[0])}, and the "
            "parser cannot read negated tasks (it would plan the opposite); say what to look "
            "for, e.g. 'a chair to carry', or give {category, affordance}"
        )
    if not tokens:
        raise reject(f"task {_shown(text)} names no known object category or affordance")
    if nouns and not candidates:
        clash = ", ".join(f"{m['text']!r} ({'/'.join(m['categories'])})" for m in nouns)
        raise reject(f"task {text!r} names objects of different categories: {clash}")
    if len(pairs) == 1:
        return Task(pairs[0][0], pairs[0][1], text)
    if not pairs:
        if affordances:
            found = ", ".join(
                f"{a['text']!r} ({a['category']}/{a['affordance']})" for a in affordances
            )
            raise reject(
                f"task {text!r}: the affordance(s) {found} do not belong to the "
                f"categor{'y' if len(candidates) == 1 else 'ies'} {candidates} its noun names"
            )
        if nouns:
            raise reject(
                f"task {text!r} names {' or '.join(candidates)} but no affordance (what it is for)"
            )
        raise reject(f"task {text!r} names no known object category or affordance")
    cats = sorted({c for c, _ in pairs})
    listed = ", ".join(f"{c}/{a}" for c, a in pairs)
    if len(cats) > 1:
        raise reject(
            f"task {text!r} is ambiguous between categories {cats} ({listed}); "
            "name the object, e.g. 'a cup' or 'a box'"
        )
    raise reject(f"task {text!r} names more than one affordance of {cats[0]}: {listed}")
