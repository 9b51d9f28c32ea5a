"""Open-vocabulary labels: a label the raw mapping does not know → its nearest raw name."""

from __future__ import annotations

import importlib.util
import threading
from collections import OrderedDict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from model.taxonomy.raw_mapping import DROP, LabelSource, RawEntry, RawMapping, Resolution
from model.taxonomy.taxonomy import label_key
from model.work_budget import WorkBudget
from model.work_budget import check as check_budget

EMBEDDING_PACKAGE = "wordllama"
# Files inside the installed `wordllama` package (pinned in constraints.txt).
TOKENIZER_FILE = Path("tokenizers") / "l2_supercat_tokenizer_config.json"
WEIGHTS_FILE = Path("weights") / "l2_supercat_256.safetensors"
WEIGHTS_KEY = "embedding.weight"
HEAD_WEIGHT = 0.5  # weight of the last word's vector (leave-one-out: 0.73 → 0.79 class accuracy)
DEFAULT_THRESHOLD = 0.70  # cosine similarity below which a label stays unknown
DEFAULT_CACHE_SIZE = 4096  # distinct labels remembered (LRU)
LOOKUP_BATCH = 256  # labels embedded and matched per matrix product, between budget checks


class OpenVocabUnavailable(RuntimeError):
    """The embedding package or its files are missing; the message says what and how to fix it."""


@dataclass(frozen=True, slots=True)
class Match:
    """The nearest raw name of a label and its cosine similarity."""

    label: str  # as given
    name: str  # the raw name matched
    cls: str  # its class, or DROP
    affordances: tuple[str, ...]  # its annotation (empty: no sub-category)
    similarity: float


class StaticEmbedding:
    """WordLlama's token table and tokenizer: text → unit vector (float32 [d])."""

    def __init__(self, tokenizer: Any, table: np.ndarray, head_weight: float = HEAD_WEIGHT):
        self.tokenizer = tokenizer
        self.table = table  # [V, d] float16 as shipped (float32 rows are taken per lookup)
        self.head_weight = float(head_weight)
        self.dim = int(table.shape[1])

    @classmethod
    def load(cls, head_weight: float = HEAD_WEIGHT) -> StaticEmbedding:
        """Read the files shipped in the `wordllama` package. Raises OpenVocabUnavailable."""
        root = package_root()
        try:
            from safetensors.numpy import load_file
            from tokenizers import Tokenizer
        except ImportError as exc:
            raise OpenVocabUnavailable(
                f"the open-vocabulary embedding needs {exc.name!r} (a dependency of "
                f"{EMBEDDING_PACKAGE!r}): reinstall the project's dependencies"
            ) from exc
        tok_path, weights_path = root / TOKENIZER_FILE, root / WEIGHTS_FILE
        for path in (tok_path, weights_path):
            if not path.is_file():
                raise OpenVocabUnavailable(
                    f"{path} is missing: the installed {EMBEDDING_PACKAGE!r} is not the pinned "
                    "version (see constraints.txt)"
                )
        tokenizer = Tokenizer.from_file(str(tok_path))
        table = load_file(str(weights_path))[WEIGHTS_KEY]  # [32000, 256] float16
        return cls(tokenizer, table, head_weight)

    def _mean(self, encodings: Sequence[Any]) -> np.ndarray:
        """float32 [n, d]: each text's mean token vector, normalized (0 for no tokens)."""
        out = np.zeros((len(encodings), self.dim), dtype=np.float32)  # [n, d]
        for i, enc in enumerate(encodings):
            if enc.ids:
                out[i] = self.table[enc.ids].astype(np.float32).mean(axis=0)
        return _unit(out)

    def embed(self, texts: Sequence[str]) -> np.ndarray:
        """float32 [n, d] unit vectors (a zero row for a text with no tokens)."""
        norm = [label_key(t) for t in texts]  # the mapping's own key: last word singular
        heads = [t.rsplit(" ", 1)[-1] for t in norm]
        encode = self.tokenizer.encode_batch
        whole = self._mean(encode(norm, add_special_tokens=False))  # [n, d]
        head = self._mean(encode(heads, add_special_tokens=False))  # [n, d]
        return _unit(whole + self.head_weight * head)


def _unit(x: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length; zero rows stay zero. x: [n, d]."""
    n = np.linalg.norm(x, axis=1, keepdims=True)  # [n, 1]
    return x / np.where(n > 0, n, 1.0)


def package_root() -> Path:
    """The installed `wordllama` folder, found without importing it. Raises OpenVocabUnavailable."""
    spec = importlib.util.find_spec(EMBEDDING_PACKAGE)
    if spec is None or not spec.submodule_search_locations:
        raise OpenVocabUnavailable(
            f"open-vocabulary labels need the {EMBEDDING_PACKAGE!r} package, which is not "
            "installed: `pip install -c constraints.txt -e .` (or `make install`) installs it; "
            "labels outside the raw mapping stay 'unknown' until then"
        )
    return Path(next(iter(spec.submodule_search_locations)))


class CacheInfo(NamedTuple):
    """The label cache's hits, misses, bound and size."""

    hits: int
    misses: int
    maxsize: int
    currsize: int


Found = tuple[Match | None, Resolution | None]  # a label's match over the threshold, resolution


class OpenVocabulary:
    """Nearest raw name of the mapping by embedding similarity, with a threshold and a cache.

    `lookup(labels)` resolves many labels at once: the cache, then one embedding and one matrix
    product per `LOOKUP_BATCH` of the rest, checking the `WorkBudget` between batches."""

    def __init__(
        self,
        mapping: RawMapping,
        embedding: StaticEmbedding,
        threshold: float = DEFAULT_THRESHOLD,
        cache_size: int = DEFAULT_CACHE_SIZE,
    ):
        if not 0.0 <= threshold <= 1.0:
            raise ValueError(f"open-vocabulary threshold must be within [0, 1], got {threshold}")
        self.mapping = mapping
        self.embedding = embedding
        self.threshold = float(threshold)
        self.entries: list[RawEntry] = list(mapping.entries.values())
        self.vectors = embedding.embed([e.raw_name for e in self.entries])  # [M, d] unit rows
        # Thread-safe and bounded (LRU): repeated labels cost a dict lookup.
        self._cache: OrderedDict[str, Found] = OrderedDict()
        self._cache_size = int(cache_size)
        self._lock = threading.Lock()
        self._hits = self._misses = 0

    @classmethod
    def load(cls, mapping: RawMapping, threshold: float = DEFAULT_THRESHOLD) -> OpenVocabulary:
        """Load the shipped embedding and index `mapping`. Raises OpenVocabUnavailable."""
        return cls(mapping, StaticEmbedding.load(), threshold)

    def _nearest(self, labels: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Entry index int64 [n] (-1: no tokens) and cosine similarity float32 [n] of each
        label's nearest raw name: one embedding and one matrix product for all of them."""
        v = self.embedding.embed(labels)  # [n, d]
        sims = v @ self.vectors.T  # [n, M]
        best = sims.argmax(axis=1)  # [n]
        sim = sims[np.arange(len(labels)), best]  # [n]
        return np.where(v.any(axis=1), best, -1), sim

    def nearest(self, label: str) -> Match | None:
        """The nearest raw name whatever its similarity; None for a label with no tokens."""
        best, sim = self._nearest([label])
        if best[0] < 0:
            return None
        e = self.entries[int(best[0])]
        return Match(label, e.raw_name, e.cls, e.affordances, float(sim[0]))

    def match(self, label: str) -> Match | None:
        """`nearest(label)` when its similarity reaches the threshold, else None (cached)."""
        return self.lookup([label])[label][0]

    def __call__(self, label: str) -> Resolution | None:
        return self.lookup([label])[label][1]

    def cached(self, label: str) -> bool:
        """Whether `label` is looked up already (its result is a dict lookup)."""
        return label in self._cache

    def lookup(self, labels: Iterable[str], budget: WorkBudget | None = None) -> dict[str, Found]:
        """Each distinct label's (match, resolution), both None below the threshold: cached
        ones first, the rest `LOOKUP_BATCH` at a time. Raises WorkCancelled from `budget`."""
        out: dict[str, Found] = {}
        missing: list[str] = []
        with self._lock:
            for label in dict.fromkeys(labels):
                hit = self._cache.get(label)
                if hit is None:
                    missing.append(label)
                    continue
                self._cache.move_to_end(label)
                self._hits += 1
                out[label] = hit
        for start in range(0, len(missing), LOOKUP_BATCH):
            check_budget(budget)
            batch = missing[start : start + LOOKUP_BATCH]
            found = self._resolve(batch)
            with self._lock:
                self._misses += len(batch)
                for label, hit in zip(batch, found, strict=True):
                    out[label] = self._cache[label] = hit
                    self._cache.move_to_end(label)
                while len(self._cache) > self._cache_size:
                    self._cache.popitem(last=False)
        return out

    def _resolve(self, labels: Sequence[str]) -> list[Found]:
        best, sims = self._nearest(labels)
        out: list[Found] = []
        for label, i, sim in zip(labels, best.tolist(), sims.tolist(), strict=True):
            if i < 0 or sim < self.threshold:
                out.append((None, None))
                continue
            e = self.entries[i]
            m = Match(label, e.raw_name, e.cls, e.affordances, sim)
            if e.cls == DROP:
                out.append((m, Resolution(None, LabelSource.DROPPED, None, e.raw_name, sim)))
                continue
            truth = self.mapping.ground_truth(e)
            out.append((m, Resolution(e.cls, LabelSource.OPEN_VOCAB, truth, e.raw_name, sim)))
        return out

    def cache_info(self) -> CacheInfo:
        """The LRU cache's hits, misses, bound and size."""
        with self._lock:
            return CacheInfo(self._hits, self._misses, self._cache_size, len(self._cache))


# --------------------------------------------------------------------------- evaluation
LOO_THRESHOLDS = (0.0, 0.5, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9)


def leave_one_out(
    vocab: OpenVocabulary, thresholds: Sequence[float] = LOO_THRESHOLDS
) -> dict[str, Any]:
    """Hide each raw name of the mapping and resolve it through the rest."""
    v = vocab.vectors  # [M, d]
    sims = v @ v.T  # [M, M]
    np.fill_diagonal(sims, -np.inf)
    nn = sims.argmax(axis=1)  # [M]
    best = sims[np.arange(len(nn)), nn]  # [M]
    cls = np.asarray([e.cls for e in vocab.entries], dtype=object)  # [M]
    affs = [frozenset(e.affordances) for e in vocab.entries]
    class_ok = cls[nn] == cls  # [M]
    sub_ok = np.asarray([class_ok[i] and affs[nn[i]] == affs[i] for i in range(len(nn))])
    top_known = np.asarray([class_ok[i] and bool(affs[nn[i]]) for i in range(len(nn))])
    top_ok = np.asarray(
        [top_known[i] and bool(affs[nn[i]] & affs[i]) for i in range(len(nn))], dtype=bool
    )
    sets = {
        "all": np.ones(len(nn), dtype=bool),
        "objects": cls != DROP,
        "annotated": np.asarray([bool(a) for a in affs]),
    }
    out: dict[str, Any] = {"names": len(nn), "head_weight": vocab.embedding.head_weight}
    for name, q in sets.items():
        values, counts = np.unique(cls[q].astype(str), return_counts=True)
        rows = []
        for th in thresholds:
            cov = q & (best >= th)
            n = int(cov.sum())
            row: dict[str, Any] = {
                "threshold": float(th),
                "coverage": n / max(int(q.sum()), 1),
                "class_accuracy": float(class_ok[cov].mean()) if n else None,
            }
            if name == "annotated":
                row["subcategory_accuracy"] = float(sub_ok[cov].mean()) if n else None
                k = cov & top_known
                row["top_affordance_accuracy"] = float(top_ok[k].mean()) if k.any() else None
                row["top_affordance_coverage"] = int(k.sum()) / max(int(q.sum()), 1)
            rows.append(row)
        out[name] = {
            "queries": int(q.sum()),
            "majority_class": str(values[counts.argmax()]),
            "majority_accuracy": float(counts.max() / counts.sum()),
            "rows": rows,
        }
    return out


class LazyOpenVocabulary:
    """A `RawMapping` fallback that loads the embedding on the first unknown label."""

    def __init__(self, mapping: RawMapping, threshold: float = DEFAULT_THRESHOLD):
        self.mapping = mapping
        self.threshold = threshold
        self.error: str | None = None
        self.used = False  # some label was resolved through it (callers then list the matches)
        self._vocab: OpenVocabulary | None = None
        self._lock = threading.Lock()

    def load(self) -> OpenVocabulary | None:
        """The vocabulary, loading it once (None, with `error` set, when unavailable)."""
        if self._vocab is None and self.error is None:
            with self._lock:
                if self._vocab is None and self.error is None:
                    try:
                        self._vocab = OpenVocabulary.load(self.mapping, self.threshold)
                    except OpenVocabUnavailable as exc:
                        self.error = str(exc)
        return self._vocab

    def __call__(self, label: str) -> Resolution | None:
        vocab = self.load()
        if vocab is None:
            return None
        res = vocab(label)
        if res is not None:
            self.used = True
        return res
