"""How the executor writes actions: templated text or a compact action vocabulary.

An action codec maps an ActionSpec to the token ids of one action step and back:
- ``TextActionCodec``: the backbone's own tokens of ``language.text(spec) + "."`` (paper Appendix C, Fig. 8:
  "pick up the apple."); STOP is the tokenizer's end-of-sequence token, so STOP is one token and the DP can
  read its probability at the position where the next action would begin;
- ``CompactActionCodec``: one token per (action, object class, receptacle class) spec of an ActionVocab.
Both parse back to the same ActionSpec exactly. The text form of actions is the domain's
(`sl3.interface.ActionLanguage`): nothing here knows any domain's action names.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from functools import lru_cache
from pathlib import Path

from sl3.interface.actions import ActionLanguage, ActionSpec
from sl3.errors import DataError
from sl3.models.tokenizer import TextTokenizer
from sl3.io import atomic_write_text

STOP_TEXT = "stop"
ACTION_VOCAB_FILE = "actions.json"


def spec_key(spec: ActionSpec) -> tuple[str, str | None, str | None]:
    return (spec.action, spec.object_class, spec.receptacle_class)


def step_text(language: ActionLanguage, spec: ActionSpec) -> str:
    """One '.'-terminated action step: 'pick up the apple.'"""
    return language.text(spec) + "."


def vocabulary_step_texts(language: ActionLanguage) -> list[str]:
    """Step texts that together use every word of the action language, so that a word vocabulary built
    with them can write any action."""
    return [text + "." for text in language.vocabulary_texts()]


def actions_to_text(language: ActionLanguage, specs: Sequence[ActionSpec], compress_repeats: bool = True) -> str:
    """Action sequence as text for the proposal model; runs of one action become 'move ahead x3.'"""
    out: list[str] = []
    i = 0
    while i < len(specs):
        j = i
        while compress_repeats and j + 1 < len(specs) and specs[j + 1] == specs[i]:
            j += 1
        count = j - i + 1
        out.append(language.text(specs[i]) + (f" x{count}." if count > 1 else "."))
        i = j + 1
    return " ".join(out)


def repeat_words(max_count: int = 100) -> list[str]:
    """The 'x2' .. 'x{max_count}' words actions_to_text may write (for word vocabularies)."""
    return [f"x{i}" for i in range(2, max_count + 1)]


class ActionVocab:
    """Compact action vocabulary: ids 0 <pad>, 1 <bos>, 2 STOP, 3 <unk>, then one id per ActionSpec."""

    PAD, BOS, STOP, UNK = 0, 1, 2, 3
    N_SPECIAL = 4

    def __init__(self, specs: Iterable[ActionSpec]):
        keys = sorted({spec_key(s) for s in specs}, key=lambda k: tuple("" if x is None else x for x in k))
        self.specs: list[ActionSpec] = [ActionSpec(*k) for k in keys]
        self.index = {spec_key(s): i + self.N_SPECIAL for i, s in enumerate(self.specs)}

    def __len__(self) -> int:
        return self.N_SPECIAL + len(self.specs)

    def encode(self, spec: ActionSpec) -> int:
        return self.index.get(spec_key(spec), self.UNK)

    def decode(self, token: int) -> ActionSpec | None:
        """The spec of an id, None for STOP; special ids other than STOP raise ValueError."""
        if token == self.STOP:
            return None
        if token < self.N_SPECIAL or token >= len(self):
            raise ValueError(f"action id {token} is not an action")
        return self.specs[token - self.N_SPECIAL]

    def save(self, directory: Path) -> None:
        atomic_write_text(Path(directory) / ACTION_VOCAB_FILE, json.dumps([list(spec_key(s)) for s in self.specs]))

    @classmethod
    def load(cls, directory: Path) -> ActionVocab:
        return cls(ActionSpec(*k) for k in json.loads((Path(directory) / ACTION_VOCAB_FILE).read_text()))


class CompactActionCodec:
    mode = "compact"

    def __init__(self, vocab: ActionVocab):
        self.vocab = vocab
        self.bos_id, self.stop_id, self.pad_id = vocab.BOS, vocab.STOP, vocab.PAD
        self.terminator_id: int | None = None
        self.size = len(vocab)
        self.never_predict = (vocab.PAD, vocab.BOS, vocab.UNK)

    def step_tokens(self, spec: ActionSpec) -> tuple[int, ...]:
        return (self.vocab.encode(spec),)

    def parse(self, tokens: Sequence[int]) -> ActionSpec | None:
        """The spec of one step's tokens; None when they are not an action."""
        if len(tokens) != 1:
            return None
        try:
            return self.vocab.decode(tokens[0])
        except ValueError:
            return None


class TextActionCodec:
    mode = "text"

    def __init__(self, tokenizer: TextTokenizer, language: ActionLanguage):
        self.tok = tokenizer
        self.language = language
        self.bos_id, self.stop_id, self.pad_id = tokenizer.bos_id, tokenizer.eos_id, tokenizer.pad_id
        # The terminator is whatever token '.' becomes right after a word (SentencePiece writes a lone
        # '.' differently), so read it off a tokenised action of the language.
        sample = language.vocabulary_texts()
        if not sample:
            raise DataError("the action language has no vocabulary texts to read the step terminator from")
        self.terminator_id = tokenizer.encode(sample[0] + ".")[-1]
        self.never_predict = tuple(sorted({tokenizer.pad_id, tokenizer.bos_id} - {tokenizer.eos_id}))
        self._cache = lru_cache(maxsize=4096)(self._tokens)

    def _tokens(self, spec: ActionSpec) -> tuple[int, ...]:
        text = step_text(self.language, spec)
        ids = tuple(self.tok.encode(text))
        if not ids or ids[-1] != self.terminator_id or self.terminator_id in ids[:-1] or self.stop_id in ids:
            raise DataError(f"action text {text!r} does not tokenise to one '.'-terminated step")
        return ids

    def step_tokens(self, spec: ActionSpec) -> tuple[int, ...]:
        return self._cache(spec)

    def parse(self, tokens: Sequence[int]) -> ActionSpec | None:
        try:
            return self.language.parse(self.tok.decode(list(tokens)))
        except ValueError:
            return None


ActionCodec = CompactActionCodec | TextActionCodec
