"""Tokenizers behind one small interface: a word-level one (tiny backbone) and a Hugging Face wrapper.

Every tokenizer exposes ``pad_id``, ``bos_id`` (decoder start), ``eos_id``, ``unk_id``, ``encode(text)``
(ids without special tokens), ``encode_source(text, max_len)`` (ids with the encoder's special tokens),
``decode(ids)`` and ``save(dir)``; ``load_tokenizer(dir)`` reads either kind back.
"""

from __future__ import annotations

import json
import re
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Protocol

from sl3.errors import DataError
from sl3.io import atomic_write_text

_WORD_RE = re.compile(r"[a-z0-9]+|[^\sa-z0-9]")
_SPACE_BEFORE_PUNCT = re.compile(r" ([.,;:!?])")
WORD_VOCAB_FILE = "vocab.json"
HF_TOKENIZER_DIR = "hf_tokenizer"


class TextTokenizer(Protocol):
    pad_id: int
    bos_id: int
    eos_id: int
    unk_id: int

    @property
    def vocab_size(self) -> int: ...

    def encode(self, text: str) -> list[int]: ...

    def encode_source(self, text: str, max_len: int) -> list[int]: ...

    def decode(self, ids: Sequence[int]) -> str: ...

    def save(self, directory: Path) -> None: ...


def words(text: str) -> list[str]:
    """Lower-cased word/punctuation split used by WordTokenizer."""
    return _WORD_RE.findall(text.lower())


class WordTokenizer:
    """Word-level tokenizer built from training texts, with <pad>, <bos>, <eos>, <unk>.

    Written here rather than with the `tokenizers` library because the tiny backbone needs nothing more
    than a lower-cased word split and an exact, dependency-free save format.
    """

    SPECIALS = ("<pad>", "<bos>", "<eos>", "<unk>")

    def __init__(self, vocab: Sequence[str]):
        if tuple(vocab[: len(self.SPECIALS)]) != self.SPECIALS:
            raise DataError(f"word vocabulary must start with {self.SPECIALS}")
        self.itos = list(vocab)
        self.stoi = {w: i for i, w in enumerate(self.itos)}
        if len(self.stoi) != len(self.itos):
            raise DataError("word vocabulary has duplicate entries")
        self.pad_id, self.bos_id, self.eos_id, self.unk_id = 0, 1, 2, 3

    @classmethod
    def build(cls, texts: Iterable[str], min_count: int = 1, max_size: int | None = None) -> WordTokenizer:
        counts = Counter(w for t in texts for w in words(t))
        ranked = sorted((w for w, c in counts.items() if c >= min_count), key=lambda w: (-counts[w], w))
        if max_size is not None:
            ranked = ranked[: max(0, max_size - len(cls.SPECIALS))]
        return cls(list(cls.SPECIALS) + ranked)

    @property
    def vocab_size(self) -> int:
        return len(self.itos)

    def encode(self, text: str) -> list[int]:
        return [self.stoi.get(w, self.unk_id) for w in words(text)]

    def encode_source(self, text: str, max_len: int) -> list[int]:
        return self.encode(text)[: max_len - 1] + [self.eos_id]

    def decode(self, ids: Sequence[int]) -> str:
        specials = {self.pad_id, self.bos_id, self.eos_id}
        toks = [self.itos[i] for i in ids if i not in specials]
        return _SPACE_BEFORE_PUNCT.sub(r"\1", " ".join(toks))

    def save(self, directory: Path) -> None:
        atomic_write_text(Path(directory) / WORD_VOCAB_FILE, json.dumps({"kind": "word", "vocab": self.itos}))

    @classmethod
    def load(cls, directory: Path) -> WordTokenizer:
        data = json.loads((Path(directory) / WORD_VOCAB_FILE).read_text())
        return cls(data["vocab"])


class HFTokenizer:
    """Wrapper of a Hugging Face tokenizer giving it the interface above.

    bos_id is the decoder start token: the model's decoder_start_token_id (T5: pad), else [CLS]/<s>.
    eos_id is [SEP] / </s>.
    """

    def __init__(self, tokenizer, decoder_start_id: int | None = None):
        self.tok = tokenizer
        self.pad_id = _first_id(tokenizer, ("pad_token_id",))
        self.eos_id = _first_id(tokenizer, ("eos_token_id", "sep_token_id"))
        self.unk_id = _first_id(tokenizer, ("unk_token_id",), default=self.pad_id)
        self.bos_id = (
            decoder_start_id
            if decoder_start_id is not None
            else _first_id(tokenizer, ("bos_token_id", "cls_token_id", "pad_token_id"))
        )

    @property
    def vocab_size(self) -> int:
        return len(self.tok)

    def encode(self, text: str) -> list[int]:
        return list(self.tok(text, add_special_tokens=False)["input_ids"])

    def encode_source(self, text: str, max_len: int) -> list[int]:
        return list(self.tok(text, add_special_tokens=True, truncation=True, max_length=max_len)["input_ids"])

    def decode(self, ids: Sequence[int]) -> str:
        text = self.tok.decode(list(ids), skip_special_tokens=True, clean_up_tokenization_spaces=True)
        return " ".join(text.split())

    def save(self, directory: Path) -> None:
        d = Path(directory) / HF_TOKENIZER_DIR
        self.tok.save_pretrained(str(d))  # into atomic_save_dir's temporary directory (a storage fault: its line)
        atomic_write_text(d / "sl3_tokenizer.json", json.dumps({"kind": "hf", "bos_id": self.bos_id}))

    @classmethod
    def load(cls, directory: Path) -> HFTokenizer:
        from transformers import AutoTokenizer

        d = Path(directory) / HF_TOKENIZER_DIR
        meta = json.loads((d / "sl3_tokenizer.json").read_text())
        return cls(AutoTokenizer.from_pretrained(str(d)), decoder_start_id=meta["bos_id"])


def _first_id(tokenizer, names: Sequence[str], default: int | None = None) -> int:
    for n in names:
        v = getattr(tokenizer, n, None)
        if v is not None:
            return int(v)
    if default is not None:
        return default
    raise DataError(f"tokenizer {type(tokenizer).__name__} has none of {list(names)}")


def load_tokenizer(directory: Path) -> TextTokenizer:
    directory = Path(directory)
    if (directory / WORD_VOCAB_FILE).exists():
        return WordTokenizer.load(directory)
    if (directory / HF_TOKENIZER_DIR).exists():
        return HFTokenizer.load(directory)
    raise DataError(f"{directory}: no tokenizer ({WORD_VOCAB_FILE} or {HF_TOKENIZER_DIR}/) found")
