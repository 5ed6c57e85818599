"""Write the declared models the variant experiments search with (run from anywhere):

    python experiments/variants/make_models.py

Each file is a ``TwoTBN.save`` of a builder of ``rocsafe_dbn.models``; the experiment configs
in this folder name them as ``[model] file`` (what the drone believes) and ``[world] file``
(the truth the simulator samples).
"""

from pathlib import Path

from rocsafe_dbn.models import (
    BinarySensor,
    Grid,
    battery_search_model,
    grid_search_model,
    noisy_position_model,
)

HERE = Path(__file__).resolve().parent
GRID = Grid.lattice(6, 6)
SENSOR = BinarySensor(fpr=0.2, fnr=0.15)
# The battery's five levels, empty to full: the detector misses more as the charge runs low.
LEVELS = [BinarySensor(0.2, fnr) for fnr in (0.6, 0.45, 0.3, 0.2, 0.15)]


def main() -> None:
    models = {
        # A drone sent to a cell arrives there 80% of the time, else next door; its GPS
        # names the right cell 80% of the time.
        "noisy_position.json": noisy_position_model(GRID, SENSOR, slip=0.2, gps_accuracy=0.8),
        # The search model the source's drone uses on the same grid (it trusts its position).
        "static_6x6.json": grid_search_model(GRID, [SENSOR]),
        # A battery that loses a level with probability 0.02 per step (about 50 steps a level).
        "battery.json": battery_search_model(GRID, LEVELS, drain=0.02),
    }
    for name, model in models.items():
        model.save(HERE / name)
        print(f"wrote {HERE / name} ({model.name})")


if __name__ == "__main__":
    main()
