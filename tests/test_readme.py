"""The README stays true: its example runs, and the defaults it states are the code's."""

import inspect
import re
from pathlib import Path

from mjrisk.envs.env import MazeEnv

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
ENVIRONMENTS = (ROOT / "docs" / "environments.md").read_text()


def test_the_python_example_runs():
    block = re.findall(r"```python\n(.*?)```", README, re.S)[0]
    exec(compile(block, "README.md", "exec"), {})


def test_the_certification_example_runs_and_says_what_it_prints(tmp_path, monkeypatch):
    block = next(b for b in re.findall(r"```python\n(.*?)```", README, re.S) if "certify=" in b)
    scope = {"mjrisk": __import__("mjrisk")}
    monkeypatch.chdir(tmp_path)  # the example saves plan.json where it runs
    exec(compile(block, "README.md", "exec"), scope)
    assert (tmp_path / "plan.json").stat().st_size > 0
    plan = scope["planner"].plan(delta=0.1)
    assert (plan.status, round(plan.risk, 3), plan.sampled, round(plan.distance, 3)) == ("certified", 0.092, True,
                                                                                          6.996)
    raw = scope["planner"].plan(delta=0.1, certify=None)
    assert round(raw.distance, 3) == 7.134
    assert scope["plan"].measure == "closed_loop" and callable(scope["controller"])


def test_stated_env_defaults_match_the_code():
    defaults = {k: p.default for k, p in inspect.signature(MazeEnv.__init__).parameters.items()}
    stated = dict(re.findall(r"`(\w+)` \(`?([\w.\"]+)`?", ENVIRONMENTS))
    for key in ("radius", "random_start", "risk_samples", "risk_noise_std", "process_noise_std", "action_noise_std"):
        assert str(defaults[key]) == stated[key], key
    assert defaults["goal_radius"] is None and "1.2 point / 1.0 Dubins" in ENVIRONMENTS


def test_quickstart_commands_are_the_ones_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text()
    assert 'pip install -e ".[test]" && python -m pytest' in README
    assert "python -m pytest" in ci and "torch==2.13.0" in ci


def test_the_readme_is_a_product_page_and_its_links_resolve():
    assert len(README.splitlines()) <= 150
    for target in re.findall(r"\]\(([^)#]+)\)", README):  # every relative link and picture is in the tree
        assert (ROOT / target).exists(), target
    for page in re.findall(r"^  - [^:]+: (\S+)$", (ROOT / "mkdocs.yml").read_text(), re.M):
        assert (ROOT / "docs" / page).is_file(), page
