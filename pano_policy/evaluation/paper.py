"""The paper's reported numbers, for the tables pano prints beside its own.

Table "our performance" (400 episodes per environment): Success Rate, SPL, OOR for Ours (LOC)
and Ours (no LOC). The ablation table (area1 subset, LOC goal check): success rate, the
column headed "SPL" (its values exceed 1, so it is not SPL as defined; the paper does not say
what it is), number of actions and timeout rate. Table III (the comparison methods):
Success, SPL, OOR averaged over the five environments; its navigator rows are the
"average" row of the first table.
"""

from __future__ import annotations

RESULTS: dict[str, dict[str, tuple[float, float, float]]] = {
    "house2": {"loc": (0.9950, 0.9810, 1.066), "no-loc": (0.9875, 0.9724, 1.053)},
    "house1": {"loc": (0.9975, 0.9811, 1.064), "no-loc": (0.9225, 0.8748, 1.252)},
    "house17": {"loc": (0.9800, 0.7853, 2.020), "no-loc": (0.9150, 0.7179, 2.389)},
    "area2": {"loc": (0.7250, 0.5536, 2.504), "no-loc": (0.6625, 0.4714, 2.948)},
    "area1": {"loc": (0.6600, 0.3954, 4.504), "no-loc": (0.5750, 0.2705, 5.896)},
    "average": {"loc": (0.8715, 0.7393, 2.232), "no-loc": (0.8125, 0.6614, 2.707)},
}
"""env -> navigator variant -> (success rate, SPL, OOR) as the paper reports them."""

ABLATION: dict[str, tuple[float, float, float, float]] = {
    "1h1g": (0.8847, 5.212, 524.003, 0.1153),
    "5h1g": (0.8925, 3.779, 478.401, 0.1075),
    "5h8g": (0.9725, 2.322, 274.846, 0.0275),
    "5h8g2s": (0.8975, 2.486, 288.162, 0.1025),
    "5h8g-conv": (0.9725, 2.865, 340.884, 0.0275),
    "15h8g-conv": (0.945, 4.412, 476.219, 0.055),
    "15h8g-lstm": (0.8125, 6.564, 685.395, 0.1875),
    "25h8g-conv": (0.9025, 4.652, 556.202, 0.0975),
}
"""pano_nav variant -> (success rate, "SPL" column, number of actions, timeout rate)."""

COMPARISON: dict[str, tuple[float, float, float]] = {
    "rtabmap": (0.2570, 0.1746, 25.89),
    "actor-critic": (0.3705, 0.2363, 4.076),
    "ppo": (0.6650, 0.5600, 3.753),
    "dfp": (0.2275, 0.1642, 8.853),
    "navigator-loc": RESULTS["average"]["loc"],
    "navigator-no-loc": RESULTS["average"]["no-loc"],
}
"""Table III: method -> (success rate, SPL, OOR) averaged over the five environments, keyed by
pano's names (the paper's "SAC" is the target-driven ``actor-critic``; the navigator's rows
are the first table's averages, not a second copy)."""
