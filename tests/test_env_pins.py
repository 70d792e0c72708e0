"""requirements.lock is the one place pins live; environment.yml must mirror it exactly."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PIN = re.compile(r"^([A-Za-z0-9_.\-]+)==([A-Za-z0-9_.+\-]+)$")


def lock_pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        m = PIN.match(line)
        assert m, f"requirements.lock: every line must be an exact 'name==version' pin, got {line!r}"
        pins[m.group(1).lower().replace("_", "-")] = m.group(2)
    return pins


def yml_pins() -> dict[str, str]:
    pins, in_pip = {}, False
    for line in (ROOT / "environment.yml").read_text().splitlines():
        if line.strip() == "- pip:":
            in_pip = True
            continue
        if in_pip and line.startswith("      - "):
            item = line.strip()[2:]
            if item.startswith("--"):
                continue
            m = PIN.match(item)
            assert m, f"environment.yml pip section: expected 'name==version', got {item!r}"
            pins[m.group(1).lower().replace("_", "-")] = m.group(2)
    return pins


def test_lock_pins_torch_exactly():
    assert lock_pins().get("torch") == "2.13.0", "torch must be pinned to exactly 2.13.0 (the CPU build)"


def test_card_packages_are_pinned():
    pins = lock_pins()
    for pkg in ["jupyter", "torch", "casadi", "highway-env", "gymnasium", "matplotlib", "meshcat",
                "stable-baselines3", "sphinx", "myst-nb", "sphinx-book-theme", "sphinx-exercise",
                "sphinx-togglebutton", "nbclient", "django-static-mathjax", "selenium", "pytest"]:
        assert pkg in pins, f"{pkg} is missing from requirements.lock"


def test_environment_yml_mirrors_lock():
    lock, yml = lock_pins(), yml_pins()
    missing = sorted(set(lock) - set(yml))
    extra = sorted(set(yml) - set(lock))
    differ = sorted(k for k in set(lock) & set(yml) if lock[k] != yml[k])
    assert not (missing or extra or differ), (
        f"environment.yml disagrees with requirements.lock: missing {missing}, extra {extra}, "
        f"different versions {[(k, lock[k], yml[k]) for k in differ]}"
    )
    assert "python=3.11" in (ROOT / "environment.yml").read_text()


def test_pyproject_pins_torch():
    text = (ROOT / "pyproject.toml").read_text()
    assert '"torch==2.13.0"' in text
