"""save_pretrained / from_pretrained shared by the controller, executor and proposal model.

A model directory holds ``config.json`` ({"model": class name, "format": 1, "config": resolved config}),
``model.safetensors`` (the state dict; shared tensors stored once), the tokenizer (``vocab.json`` or
``hf_tokenizer/``), ``backbone/`` (Hugging Face configs to rebuild the architecture offline) and any
model-specific files (the executor's ``actions.json``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Self

from safetensors.torch import load_model, save_model
from torch import nn

from sl3.errors import DataError
from sl3.models.config import config_from_dict, config_to_dict
from sl3.models.tokenizer import load_tokenizer

CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"
FORMAT = 1


class Saveable(nn.Module):
    """Mixin: subclasses define ``config_class`` and ``_from_saved(config, tokenizer, directory, **build)``."""

    config_class: type
    config: Any
    tokenizer: Any
    backbone: Any

    def save_pretrained(self, directory: str | Path) -> Path:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        meta = {"model": type(self).__name__, "format": FORMAT, "config": config_to_dict(self.config)}
        (d / CONFIG_FILE).write_text(json.dumps(meta, indent=2) + "\n")
        self.tokenizer.save(d)
        self.backbone.save_structure(d)
        self._save_extra(d)
        save_model(self, str(d / WEIGHTS_FILE))
        return d

    def _save_extra(self, directory: Path) -> None:
        """Model-specific files (none by default)."""

    @classmethod
    def from_pretrained(cls, directory: str | Path, map_location: str | None = None) -> Self:
        """The model saved in ``directory``, bit-identical, in eval mode (models that need more to be
        rebuilt, e.g. the domain's action language, override this with those arguments)."""
        return cls._load_pretrained(directory, map_location)

    @classmethod
    def _load_pretrained(cls, directory: str | Path, map_location: str | None, **build: Any) -> Self:
        """Rebuild the architecture from the files of ``directory`` (``build`` goes to ``_from_saved``),
        then load its weights."""
        d = Path(directory)
        try:
            meta = json.loads((d / CONFIG_FILE).read_text())
        except FileNotFoundError:
            raise DataError(f"{d / CONFIG_FILE}: no saved model here") from None
        if meta.get("model") != cls.__name__:
            raise DataError(f"{d / CONFIG_FILE}: holds a {meta.get('model')}, not a {cls.__name__}")
        config = config_from_dict(cls.config_class, meta["config"])
        model = cls._from_saved(config, load_tokenizer(d), d, **build)
        load_model(model, str(d / WEIGHTS_FILE), strict=True, device=map_location or "cpu")
        model.eval()
        return model

    @classmethod
    def _from_saved(cls, config: Any, tokenizer: Any, directory: Path, **build: Any) -> Self:
        raise NotImplementedError
