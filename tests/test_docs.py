"""Documentation that is generated must be current."""
from sph_taichi.config.reference import BEGIN, END, markdown, update_readme

from conftest import ROOT


def test_readme_key_reference_is_current():
    text = (ROOT / "README.md").read_text()
    assert BEGIN in text and END in text
    assert update_readme(text) == text, "run: python scripts/gen_config_reference.py"
    assert "`numerics.dx`" in markdown() and "`fluids.N.size`" in markdown()


def test_readme_first_screen_has_install_and_test_commands():
    first = "\n".join((ROOT / "README.md").read_text().splitlines()[:25])
    assert "pip install -e" in first and "python -m sph_taichi configs/dam_break.yaml" in first
    assert "python -m pytest" in first
