"""docs/configuration.md is the page the code generates: it cannot drift from the schema
(the registries, the controllers' constructors, SimOptions)."""

from pathlib import Path

from nsmc.scenario.config_doc import render

DOC = Path(__file__).resolve().parents[1] / "docs" / "configuration.md"


def test_configuration_page_is_current():
    assert DOC.read_text() == render(), (
        "docs/configuration.md is stale: python -m nsmc.scenario.config_doc > "
        "docs/configuration.md")


def test_the_page_names_every_section_and_kind():
    from nsmc.controllers import presets
    from nsmc.scenario.config import PLANT_KINDS, SECTIONS

    text = render()
    ours = [*(k for k, b in PLANT_KINDS.items() if b.__module__.startswith("nsmc.")),
            *(k for k, p in presets().items() if p.cls.__module__.startswith("nsmc."))]
    assert len(ours) >= 20  # six plant kinds, fourteen presets
    for name in [*SECTIONS, *ours]:
        assert f"`{name}`" in text or f"[{name}]" in text, name
