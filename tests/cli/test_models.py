"""`sl3 models show` on a saved model (JSON output)."""

from __future__ import annotations

import json

from sl3.cli import main
from sl3.models import BackboneConfig, Controller, ControllerConfig, count_parameters


def test_models_show_json(tmp_path, capsys):
    c = Controller(ControllerConfig(backbone=BackboneConfig(d_model=32, n_heads=2, d_ff=64)), texts=["go to the sink"])
    c.save_pretrained(tmp_path / "c")
    assert main(["models", "show", str(tmp_path / "c"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "Controller" and out["params"] == count_parameters(c)
    assert out["config"]["backbone"]["d_model"] == 32
