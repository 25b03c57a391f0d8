"""Write the scene key reference (generated from the schema) into README.md."""
from pathlib import Path

from sph_taichi.config.reference import update_readme

readme = Path(__file__).resolve().parent.parent / "README.md"
readme.write_text(update_readme(readme.read_text()))
print(f"updated {readme}")
