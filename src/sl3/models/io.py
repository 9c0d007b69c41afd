"""save_pretrained / from_pretrained shared by the controller, executor and proposal model.

A model directory holds ``config.json`` ({"model": class name, "format": 1, "config": resolved config,
"files_sha256": {file: SHA-256} of every other file}), ``model.safetensors`` (the state dict; shared tensors stored
once), the tokenizer (``vocab.json`` or ``hf_tokenizer/``), ``backbone/`` (Hugging Face configs to rebuild
the architecture offline) and any model-specific files (the executor's ``actions.json``).

Loading validates before it trusts: a missing, truncated, bit-flipped or swapped file is a DataError naming
the file, what is wrong and what to do (`check_model_dir`), never a traceback from safetensors or json.
Directories saved before the digests existed load without that check.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, TypeVar

from safetensors import safe_open
from safetensors.torch import _remove_duplicate_names, load_model
from safetensors.torch import save as safetensors_bytes
from torch import nn

from sl3.errors import DataError, UsageError
from sl3.io import atomic_write_bytes, atomic_write_text, make_dir, read_json, sha256_file
from sl3.models.config import config_from_dict, config_to_dict
from sl3.models.tokenizer import load_tokenizer

CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"
FORMAT = 1
FIX = "retrain the run or restore the model directory from a copy"


def read_model_meta(directory: str | Path) -> dict[str, Any]:
    """The model directory's config.json, checked: a JSON object with "model", "format" and "config"."""
    d = Path(directory)
    path = d / CONFIG_FILE
    if not d.is_dir():
        raise DataError(f"{d}: no such model directory; {FIX}")
    if not path.is_file():
        raise DataError(f"{path}: missing, so {d} is not a saved model; {FIX}")
    try:
        meta = read_json(path, "the saved model's config", FIX)
    except UsageError as exc:  # the same line, as the DataError the readers of model files raise
        raise DataError(str(exc)) from None
    missing = [k for k in ("model", "format", "config") if k not in meta]
    if missing:
        raise DataError(f"{path}: missing key(s) {missing}; {FIX}")
    if not isinstance(meta["model"], str) or not isinstance(meta["config"], dict):
        raise DataError(f"{path}: \"model\" must be a class name and \"config\" an object; {FIX}")
    if meta["format"] != FORMAT:
        raise DataError(f"{path}: model format {meta['format']!r}, this sl3 reads format {FORMAT}; {FIX}")
    return meta


def _saved_files(directory: Path) -> list[Path]:
    """The files of a saved model besides config.json (weights, tokenizer, backbone structure, extras)."""
    return sorted(p for p in directory.rglob("*") if p.is_file() and p != directory / CONFIG_FILE)


def file_digests(directory: Path) -> dict[str, str]:
    return {str(p.relative_to(directory)): sha256_file(p) for p in _saved_files(directory)}


def check_files(directory: str | Path, meta: dict[str, Any]) -> None:
    """The weights file exists, every file config.json recorded is there with the same SHA-256 (a truncated,
    damaged or swapped file is found without building the model), and the weights are readable."""
    d = Path(directory)
    path = d / WEIGHTS_FILE
    if not path.is_file():
        raise DataError(f"{path}: the model's weights are missing; {FIX}")
    digests = meta.get("files_sha256", {})
    if not isinstance(digests, dict):
        raise DataError(f"{d / CONFIG_FILE}: \"files_sha256\" must be an object; {FIX}")
    for name, want in sorted(digests.items(), key=lambda kv: kv[0] != WEIGHTS_FILE):  # the weights first
        f = d / name
        if not f.is_file():
            raise DataError(f"{f}: missing from the saved model; {FIX}")
        if sha256_file(f) != want:
            what = "weights" if name == WEIGHTS_FILE else "file"
            raise DataError(f"{f}: the {what} differ from those saved (truncated, damaged or replaced: the "
                            f"SHA-256 does not match {CONFIG_FILE}); {FIX}")
    try:
        with safe_open(str(path), framework="pt") as f:
            f.keys()
    except Exception as exc:  # noqa: BLE001 - safetensors raises its own error types; one clear line
        raise DataError(f"{path}: not a readable safetensors file (truncated or damaged: {exc}); {FIX}") from None


def check_model_dir(directory: str | Path, expect: str | None = None) -> dict[str, Any]:
    """Validate a saved model directory without building the model; returns its config.json."""
    meta = read_model_meta(directory)
    if expect is not None and meta["model"] != expect:
        raise DataError(f"{Path(directory) / CONFIG_FILE}: the saved model's class is {meta['model']!r}, expected "
                        f"{expect!r} (swapped model directories?); {FIX}")
    check_files(directory, meta)
    return meta


SaveableT = TypeVar("SaveableT", bound="Saveable")


def weights_bytes(model: nn.Module) -> bytes:
    """The bytes safetensors' `save_model` writes (shared tensors stored once, named in the metadata), made
    in memory so that sl3.io writes them: safetensors' own file writer reports a full disk as its own
    SafetensorError (a Rust io error in the text), not as an OSError with the errno and the path."""
    state = model.state_dict()
    metadata: dict[str, str] = {}
    for kept, removed in _remove_duplicate_names(state).items():
        for name in removed:
            metadata.setdefault(name, kept)
            del state[name]
    return safetensors_bytes({k: v.contiguous() for k, v in state.items()}, metadata=metadata or None)


class Saveable(nn.Module):
    """Mixin: subclasses define ``config_class`` and ``_from_saved(config, tokenizer, directory, **build)``."""

    config_class: type
    config: Any
    tokenizer: Any
    backbone: Any

    def save_pretrained(self, directory: str | Path) -> Path:
        d = make_dir(directory)
        self.tokenizer.save(d)
        self.backbone.save_structure(d)
        self._save_extra(d)
        atomic_write_bytes(d / WEIGHTS_FILE, weights_bytes(self))
        # config.json last, with the digests of the other files, so that a damaged one is recognised
        meta = {"model": type(self).__name__, "format": FORMAT, "config": config_to_dict(self.config),
                "files_sha256": file_digests(d)}
        atomic_write_text(d / CONFIG_FILE, json.dumps(meta, indent=2) + "\n")
        return d

    def _save_extra(self, directory: Path) -> None:
        """Model-specific files (none by default)."""

    @classmethod
    def from_pretrained(cls: type[SaveableT], directory: str | Path, map_location: str | None = None) -> SaveableT:
        """The model saved in ``directory``, bit-identical, in eval mode (models that need more to be
        rebuilt, e.g. the domain's action language, override this with those arguments)."""
        return cls._load_pretrained(directory, map_location)

    @classmethod
    def _load_pretrained(cls: type[SaveableT], directory: str | Path, map_location: str | None, **build: Any
                         ) -> SaveableT:
        """Rebuild the architecture from the files of ``directory`` (``build`` goes to ``_from_saved``),
        then load its weights. Every file is validated first (`check_model_dir`); a file that still does not
        fit (a vocabulary of the wrong size, weights of another architecture) is a DataError too."""
        d = Path(directory)
        meta = check_model_dir(d, expect=cls.__name__)
        try:
            config = config_from_dict(cls.config_class, meta["config"])
            model = cls._from_saved(config, load_tokenizer(d), d, **build)
            load_model(model, str(d / WEIGHTS_FILE), strict=True, device=map_location or "cpu")
        except DataError as exc:
            raise DataError(f"{d}: {exc}; {FIX}") from None
        except (UsageError, ValueError, TypeError, KeyError, IndexError, AttributeError, OSError,
                RuntimeError) as exc:
            # the files parsed but do not fit together (e.g. weights of another architecture, a vocabulary of
            # another size, a config field of the wrong type): the directory, not the code, is wrong
            what = str(exc).strip().splitlines()[0][:300] if str(exc).strip() else type(exc).__name__
            raise DataError(f"{d}: the saved {cls.__name__} cannot be rebuilt from its files ({what}); "
                            f"{FIX}") from None
        model.eval()
        return model

    @classmethod
    def _from_saved(cls: type[SaveableT], config: Any, tokenizer: Any, directory: Path, **build: Any) -> SaveableT:
        raise NotImplementedError
