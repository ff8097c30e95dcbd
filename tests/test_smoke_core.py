"""First numbers of the core, worked out by hand."""

import numpy as np

from csc_env.config import load_config
from csc_env.core import Grid, make_layout


def test_table4_sub_area_areas():
    cfg = load_config("configs/paper.yaml")
    lay = make_layout(Grid.from_config(cfg), cfg.mission.design, segregated=True)
    # (160, 112) on the 200 x 200 grid of 50 m cells: 160*112*2500 m^2 = 44.8 km^2, ...
    np.testing.assert_allclose(lay.sub_area_km2(Grid.from_config(cfg)), [44.8, 11.2, 35.2, 8.8])
