"""docs/api.md: its examples run as written, in order, in an empty folder, and do what the page says."""
import re
from pathlib import Path

import numpy as np

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def examples() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)


def test_the_api_page_examples_run_and_do_what_it_says(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocks = examples()
    assert len(blocks) == 4
    space: dict = {}
    for block in blocks:
        exec(compile(block, f"{DOC.name} example", "exec"), space)

    result = space["result"]
    assert result.folder == Path("results/api-pair") and (result.folder / "experiment.toml").exists()
    assert [r["seed"] for r in result.summary["runs"]] == [3, 4] and result.summary["command"] is None
    assert space["rerun"].summary["runs"] == result.summary["runs"]

    brain, learner = space["brain"], space["learner"]
    assert np.array_equal(brain.state.w[0], learner.w[0]) and brain.n_agents == 4
    fresh = space["Brain"](seeds=range(4), network=space["network"], params=space["params"])
    assert all(np.array_equal(brain.state.w[i], fresh.state.w[i]) for i in (1, 2, 3))      # the refusal changed nothing

    world = space["world"]
    assert abs(world.time() - 2.0) < 1e-9
    assert world.poses()[0, 0] > 0.35 and world.poses()[1, 0] < 0.65        # both drove forward, towards each other
