"""File layouts as data: each npz / CSV / JSON layout is one `Layout` of `Entry`s (a key
pattern, its shape in named dimensions, unit, dtype and meaning). The command line's help, the
files' metadata and the documentation are made from them, and `Layout.validate` checks a
written file against its layout (the tests run it on every file each command writes).

Key patterns: literal text and `<placeholder>`s, e.g. `eps<eps>_min_<state>`. A placeholder
matches one of the names in `vocab[placeholder]` when they are given, else any name of
letters, digits and `_ . + -`. When several entries match a key, the one with the most
literal text wins (so `LTR_t` is an output, not a state). Shapes are tuples of dimension names
(`("W", "N", "T")`) or numbers; every dimension name must have one size throughout a file.
"""

import dataclasses
import re

import numpy as np


@dataclasses.dataclass(frozen=True)
class Entry:
    """One key (pattern) of a layout: `shape` (dimension names or sizes), `unit`, `meaning`,
    `dtype` (`f` float, `i` integer, `b` bool, `U` text, `J` any JSON value), and `when` it is
    written (empty: always). A dimension name may hold a placeholder of the key
    (`T_<run>`: each run its own length)."""

    key: str
    shape: tuple
    unit: str
    meaning: str
    dtype: str = "f"
    when: str = ""

    def regex(self, vocab: dict) -> re.Pattern:
        """The pattern as a regular expression, one named group per placeholder."""
        out, pos = [], 0
        for m in re.finditer(r"<(\w+)>", self.key):
            out.append(re.escape(self.key[pos:m.start()]))
            names = vocab.get(m.group(1))
            alt = ("|".join(re.escape(n) for n in sorted(names, key=len, reverse=True))
                   if names else r"[A-Za-z0-9_.+\-]+")
            out.append(f"(?P<{m.group(1)}>{alt})")
            pos = m.end()
        out.append(re.escape(self.key[pos:]))
        return re.compile("".join(out))

    @property
    def literal(self) -> int:
        """How much literal text the pattern has (the more, the more specific)."""
        return len(re.sub(r"<\w+>", "", self.key)) + (1000 if "<" not in self.key else 0)

    def shape_text(self) -> str:
        return "(" + ", ".join(str(d) for d in self.shape) + ("," if len(self.shape) == 1
                                                              else "") + ")"


@dataclasses.dataclass(frozen=True)
class Layout:
    """A file layout: `name` (e.g. `simulate`), `kind` (`npz`, `csv`, `json`), what the file
    is (`title`), its `dims` ({dimension: meaning}), `entries`, the `metadata` keys of its
    JSON metadata entry ({key: meaning}), and the names placeholders stand for where the
    layout fixes them (`vocab`, {placeholder: names}; more come with `validate`)."""

    name: str
    kind: str
    title: str
    dims: dict
    entries: tuple
    metadata: dict = dataclasses.field(default_factory=dict)
    vocab: dict = dataclasses.field(default_factory=dict)

    def text(self) -> str:
        """The layout in one paragraph (the `layout` of the files' metadata and of `--help`)."""
        rows = []
        for e in self.entries:
            when = f", {e.when}" if e.when else ""
            unit = f" [{e.unit}]" if e.unit else ""
            rows.append(f"{e.key} {e.shape_text()}{unit}: {e.meaning}{when}")
        dims = ", ".join(f"{k} {v}" for k, v in self.dims.items())
        return f"{self.title}. " + "; ".join(rows) + (f". Dimensions: {dims}." if dims else ".")

    def markdown(self) -> str:
        """The layout as a Markdown section (the documentation's file layouts)."""
        out = [f"## `{self.name}` ({self.kind})", "", self.title + ".", "",
               "| key | shape | unit | dtype | meaning | written |", "|---|---|---|---|---|---|"]
        for e in self.entries:
            out.append(f"| `{e.key}` | {e.shape_text()} | {e.unit or ''} | {e.dtype} | "
                       f"{e.meaning} | {e.when or 'always'} |")
        if self.dims:
            out += ["", "Dimensions: " + "; ".join(f"`{k}` {v}" for k, v in self.dims.items())
                    + "."]
        if self.metadata:
            out += ["", "Metadata (JSON):", ""]
            out += [f"- `{k}`: {v}" for k, v in self.metadata.items()]
        return "\n".join(out) + "\n"

    def match(self, key: str, vocab: dict | None = None) -> Entry | None:
        """The entry that `key` belongs to (the most specific match), or None."""
        vocab = {**self.vocab, **(vocab or {})}
        hits = [e for e in self.entries if e.regex(vocab).fullmatch(key)]
        return max(hits, key=lambda e: e.literal) if hits else None

    def validate(self, arrays: dict, vocab: dict | None = None,
                 metadata: dict | None = None) -> list[str]:
        """The problems of a file's `arrays` ({key: array}) against this layout: keys that no
        entry names, entries written always but missing, dtypes, shapes and dimension sizes
        that disagree, metadata keys missing. An empty list: the file fits the layout."""
        problems, sizes, seen = [], {}, set()
        for key, value in arrays.items():
            if key == "metadata" and self.kind == "npz":
                continue
            entry = self.match(key, vocab)
            if entry is None:
                problems.append(f"{self.name}: key {key!r} is not in the layout")
                continue
            seen.add(entry.key)
            groups = entry.regex({**self.vocab, **(vocab or {})}).fullmatch(key).groupdict()
            problems += _check_value(self.name, key, entry, value, sizes, groups)
        for e in self.entries:
            if not e.when and e.key not in seen:
                problems.append(f"{self.name}: {e.key!r} is missing (written always)")
        if metadata is not None:
            problems += [f"{self.name}: metadata {k!r} is missing" for k in self.metadata
                         if k not in metadata]
        return problems


def _check_value(layout: str, key: str, entry: Entry, value, sizes: dict,
                 groups: dict) -> list[str]:
    if entry.dtype == "J":
        return []
    a = np.asarray(value)
    kind = {"f": "f", "i": "iu", "b": "b", "U": "U"}[entry.dtype]
    out = []
    if a.dtype.kind not in kind and not (entry.dtype == "f" and a.dtype.kind in "iu"):
        out.append(f"{layout}: {key} has dtype {a.dtype}, the layout says {entry.dtype}")
    if a.ndim != len(entry.shape):
        return out + [f"{layout}: {key} has shape {a.shape}, the layout says "
                      f"{entry.shape_text()}"]
    for dim, n in zip(entry.shape, a.shape):
        if isinstance(dim, int):
            if n != dim:
                out.append(f"{layout}: {key} has shape {a.shape}, the layout says "
                           f"{entry.shape_text()}")
            continue
        dim = re.sub(r"<(\w+)>", lambda m: groups.get(m.group(1), m.group(0)), dim)
        if sizes.setdefault(dim, n) != n:
            out.append(f"{layout}: {key} has {dim} = {n}, other keys {dim} = {sizes[dim]}")
    return out
