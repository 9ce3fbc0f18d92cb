"""Make the pictures the documentation shows, from the current code.

    python docs/make_images.py

writes :data:`IMAGES` under docs/images/:

- ``line-diagram.png``: the line diagram of the bundled example metro's report (the
  first plot of the ``report.html`` that ``essize run --out report`` writes): stations,
  substations with their ratings, the devices of the chosen plan with their sizes, the
  surplus a device at each candidate site would absorb and the gradient profile. It is
  the library's own plot, ``essize.plots.line_diagram_figure``, of ``essize run``'s result
  on ``configs/example-metro.yaml`` (the whole pipeline, the sizing with the network in
  the loop included, so it takes as long as that run).

README.md shows it; tests/test_readme.py checks that this script names every image it
writes and that each is there.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IMAGES_DIR = ROOT / "docs" / "images"
IMAGES = ("line-diagram.png",)


def line_diagram(path: Path) -> Path:
    """The example metro's line diagram, as its report draws it, at ``path``."""
    sys.path.insert(0, str(ROOT))
    from essize.config import default_run_study_path, load_study
    from essize.pipeline import run_study
    from essize.plots import line_diagram_figure, save_figure

    result = run_study(load_study(default_run_study_path()))
    return save_figure(line_diagram_figure(result), path)


def main() -> int:
    IMAGES_DIR.mkdir(parents=True, exist_ok=True)
    path = line_diagram(IMAGES_DIR / IMAGES[0])
    print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
