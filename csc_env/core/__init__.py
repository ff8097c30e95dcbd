"""The numpy simulation core: no pettingzoo, SB3, pymoo or matplotlib import here."""

from csc_env.core.layout import Layout, design_from_vector, make_layout, sub_area_rects
from csc_env.core.models import (
                     consensus_weights,
                     log_odds_from_prob,
                     look_increments,
                     neighbour_graph,
                     prob_from_log_odds,
                     uncertainty,
                     unicycle_step,
                     wrap_angle,
)
from csc_env.core.simulation import STREAM_SEED_FLOOR, MissionMetrics, Simulation, episode_seeds, sensor_key
from csc_env.core.warmup import warmup
from csc_env.core.world import Grid, World, gaussian_mixture, make_world, prior_from_mixture

__all__ = [
    "Grid", "World", "make_world", "gaussian_mixture", "prior_from_mixture",
    "Layout", "make_layout", "sub_area_rects", "design_from_vector",
    "Simulation", "MissionMetrics", "sensor_key", "episode_seeds", "STREAM_SEED_FLOOR",
    "consensus_weights", "log_odds_from_prob", "look_increments", "neighbour_graph",
    "prob_from_log_odds", "uncertainty", "unicycle_step", "wrap_angle", "warmup",
]
