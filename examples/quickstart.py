"""Train the paper's method on a map of your own, then compare with plain Q-learning.

Run: python examples/quickstart.py [MAP]   (default: examples/custom_map.txt; or a built-in name)
"""

import sys
from pathlib import Path

from abshape.agents.config import TabularConfig
from abshape.envs.grid import grid_mdp
from abshape.envs.maps import load_map
from abshape.envs.rooms import region_mapping, room_mdp
from abshape.hierarchy import Level, train_hierarchy
from abshape.mdp import finite_horizon_evaluation, greedy_policy, value_iteration

TIME_LIMIT = 50


def main(map_arg: str) -> None:
    grid = load_map(map_arg)
    ground = grid_mdp(grid, fail_prob=0.05, gamma=0.95)
    rooms = Level("rooms", room_mdp(grid, fail_prob=0.1, gamma=0.9),
                  TabularConfig("q_learning", total_steps=10_000, time_limit=30))
    shaped = Level("grid", ground,
                   TabularConfig("active_passive", total_steps=20_000, time_limit=TIME_LIMIT,
                                 epsilon_start=0.5),
                   mapping=region_mapping(grid))
    plain = Level("grid", ground,
                  TabularConfig("q_learning", total_steps=20_000, time_limit=TIME_LIMIT))

    optimum = value_iteration(ground)
    _, opt_len = finite_horizon_evaluation(ground, greedy_policy(optimum.q_values, 1e-9),
                                           TIME_LIMIT)
    print(f"{grid.name}: {grid.n_cells} cells, {grid.n_regions} regions; optimal expected "
          f"length {opt_len[ground.start_state()]:.2f}")
    for name, levels in (("shaped", [rooms, shaped]), ("q-learning", [plain])):
        result = train_hierarchy(levels, seeds=range(5))
        final = [run.exact_length[-1] for run in result.ground]
        print(f"  {name:10s} final expected length per seed: "
              + " ".join(f"{x:.1f}" for x in final))


if __name__ == "__main__":
    default = Path(__file__).with_name("custom_map.txt")
    main(sys.argv[1] if len(sys.argv) > 1 else str(default))
