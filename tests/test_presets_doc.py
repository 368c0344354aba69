"""docs/guide/presets.md is the page the code generates: each preset's live
hyperparameters on the paper arm, built by its sizing rule (it cannot drift from the
rules), and it shows what the sizing rule changed."""

from pathlib import Path

from nsmc.controllers import presets
from nsmc.experiments.presets_doc import render

DOC = Path(__file__).resolve().parents[1] / "docs" / "guide" / "presets.md"


def test_presets_page_is_current():
    assert DOC.read_text() == render(), (
        "docs/guide/presets.md is stale: python -m nsmc.experiments.presets_doc > "
        "docs/guide/presets.md")


def test_the_page_has_every_preset_and_the_recommended_values():
    text = render()
    for name, p in presets().items():
        if p.cls.__module__.startswith("nsmc."):
            assert f"## `{name}`" in text, name
    rec = text.split("## `nsmc_recommended`", 1)[1].split("\n## ", 1)[0]
    # U_max = 0.75 tau_max and mu = 0.2: the recommended rule's values, not the defaults
    assert "| `U_max` | **[375, 150]** |" in rec
    assert "| `mu` | **0.2** |" in rec
