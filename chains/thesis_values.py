"""The thesis's programme layout and its published values, shared by `run thesis`, its report and `pool`."""

PAIR_TIMES = ["1m", "3m", "5m", "7m", "10m", "12m", "15m", "20m"]
CHAIN_TIMES = ["1m", "3m", "5m", "7m", "10m", "12m", "15m", "20m"]
REWARD_CONDITIONS = [(1.0, -0.5), (1.0, -1.0), (0.5, -0.5), (0.5, -1.0)]     # Fig. 6.3 (DA_r, DA_p)


def condition_folder(da_reward: float, da_punish: float) -> str:
    """The sub-folder of a programme holding the Fig. 6.3 condition (DA_r, DA_p)."""
    return f"emergence_da{da_reward:g}_{da_punish:g}"


THESIS_PAIRS = {"5m": "0.65 (0.17)", "7m": "0.78 (0.18)", "10m": "0.95 (0.10)", "12m": "0.99 (0.05)",
                "15m": "≈ 1", "20m": "≈ 1"}
THESIS_CHAINS = {"1m": "nearly all fail from generation 1", "3m": "most fail by generation 3",   # §5.3, §5.4
                 "5m": "most fail by generation 3", "10m": "most fail by generation 9", "12m": "4 of 10 failed by generation 9",
                 "15m": "none fail in 10 generations", "20m": "none fail in 10 generations"}
THESIS_TABLE_51 = {"SR": [-1.2269, -0.9449, -0.8894, -0.3604, 0.1025, -0.2467, -0.7068, 1.0000],   # per CHAIN_TIMES
                   "WR": [-1.2068, -1.6615, -0.5618, 0.2502, 0.2221, 0.6204, 0.6995, 0.9459]}
THESIS_SOCIETY = {"1m": "E", "3m": "E", "5m": "E", "10m": "A", "12m": "A", "15m": "B", "20m": "B"}   # Table 7.1
# Counts the thesis states outright (§5.3, Fig. 5.4): (failed chains, chains) by generation 9.
THESIS_FAILED_BY_9 = {"12m": (4, 10), "15m": (0, 10), "20m": (0, 10)}
THESIS_EMERGENCE = {"first_min": 8, "median_min": 22, "last_min": 47, "R": 27, "L": 33}
LONG_CHAIN_EARLY = (2, 5)          # §6.2: dancing first emerges at generations 2-5 in all 8 chains
