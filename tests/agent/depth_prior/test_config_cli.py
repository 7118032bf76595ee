"""Command-line flags from config dataclasses (tyro): nested fields and field docstrings as help."""

from __future__ import annotations

import pytest
import tyro

from rgbgrasp_agent.depth_prior.train import TrainConfig


def test_flags_parse_into_the_config_and_help_comes_from_field_docstrings(capsys) -> None:
    cfg = tyro.cli(
        TrainConfig,
        args=["--epochs", "3", "--widths", "8", "16", "--max-minutes", "1.5", "--val-data", "None"],
    )
    assert cfg.epochs == 3 and cfg.widths == (8, 16) and cfg.max_minutes == 1.5
    assert cfg.val_data is None and cfg.lr == TrainConfig.lr
    with pytest.raises(SystemExit):
        tyro.cli(TrainConfig, args=["--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "Passes over the training images" in help_text
    assert "--run-dir" in help_text
