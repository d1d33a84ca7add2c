"""The documentation builds strictly (Sphinx with -W --keep-going -n: any warning or broken
reference fails it), its generated references follow the code (every schema key and every
command-line option is on its page), every example script is on the examples page, and a broken
reference does fail the build."""

import argparse
import html
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tiltcopter import cli, schema

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def sphinx(src: Path, out: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-n", "-q", "-b", "html",
                           str(src), str(out)], capture_output=True, text=True, timeout=300)


def text_of(page: Path) -> str:
    """A built page's visible text (tags stripped, entities decoded)."""
    body = re.sub(r"<script.*?</script>|<style.*?</style>", "", page.read_text(encoding="utf-8"), flags=re.S)
    return html.unescape(re.sub(r"<[^>]+>", "", body))


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("docs") / "html"
    r = sphinx(DOCS, out)
    assert r.returncode == 0, f"strict docs build failed:\n{r.stderr[-5000:]}"
    assert "WARNING" not in r.stderr and "ERROR" not in r.stderr, r.stderr
    return out


def test_the_pages_are_built(built):
    for page in ("index", "quickstart", "model", "vehicle-file", "scenario-file", "controllers", "cli", "examples",
                 "api"):
        assert (built / f"{page}.html").is_file(), page


def test_quickstart_starts_with_the_readmes_two_commands(built):
    readme = re.search(r"```bash\n(.*?)```", (ROOT / "README.md").read_text(), re.S)[1].splitlines()[:2]
    text = text_of(built / "quickstart.html")
    first = [text.find(line) for line in readme]
    assert all(i >= 0 for i in first) and first[0] < first[1]
    assert text.index(readme[0]) < text.index("The run folder")       # before anything else is explained


def _keys(s: dict) -> set[str]:
    keys = set(s.get("properties", {}))
    for d in s.get("$defs", {}).values():
        keys |= set(d.get("properties", {}))
    return keys


@pytest.mark.parametrize("kind", ["vehicle", "scenario"])
def test_file_references_hold_every_key_of_the_schema(built, kind):
    s = schema.vehicle_schema() if kind == "vehicle" else schema.scenario_schema()
    text = text_of(built / f"{kind}-file.html")
    own = s if kind == "vehicle" else {"properties": s["properties"],
                                       "$defs": {k: v for k, v in s["$defs"].items()
                                                 if k not in schema.vehicle_schema()["$defs"] and k != "VehicleFile"}}
    missing = sorted(k for k in _keys(own) if k not in text)
    assert not missing
    for name in own["$defs"]:                                          # a section per table
        assert re.search(rf"\b{name}\b", text), name
    # angles in degrees as the file writes them, with the unit said so
    if kind == "vehicle":
        assert "min_deg" in text and "Lower angle limit, deg" in text and "(degrees in a file)" not in text


def test_cli_reference_holds_every_command_and_option(built):
    text = text_of(built / "cli.html")
    parser = cli._parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        assert f"tiltcopter {name}" in text, name
        for a in p._actions:
            for opt in a.option_strings:
                if opt not in ("-h", "--help"):
                    assert opt in text, (name, opt)


def test_every_example_is_on_the_examples_page(built):
    text = text_of(built / "examples.html")
    for script in sorted((ROOT / "examples").glob("*.py")):
        first = script.read_text().split('"""')[1].splitlines()[0]
        assert first in text, script.name


def test_the_model_page_gives_the_papers_equations(built):
    text = text_of(built / "model.html")
    for eq in ("1, 4", "7", "8", "12, 13", "15, 16, 17", "9, 11", "10", "25"):
        assert f"\\tag{{{eq}}}" in text, eq


def test_no_page_cites_files_users_do_not_have(built):
    for page in built.glob("*.html"):
        text = text_of(page)
        assert "NOTES.md" not in text and "../shared" not in text, page.name


def test_no_shipped_file_cites_files_users_do_not_have():
    """Presets, data, scenarios and sources of the package stand alone: none names the project's
    reading notes or the folder beside the checkout."""
    package = ROOT / "src" / "tiltcopter"
    files = [f for f in package.rglob("*") if f.is_file() and f.suffix in (".py", ".toml", ".csv", ".json", ".md")]
    assert len(files) > 30
    for f in files:
        text = f.read_text(encoding="utf-8", errors="replace")
        assert "NOTES.md" not in text and "../shared" not in text, f.relative_to(ROOT)


def test_a_broken_reference_fails_the_build(tmp_path):
    src = tmp_path / "docs"
    src.mkdir()
    shutil.copy(DOCS / "conf.py", src / "conf.py")
    shutil.copytree(DOCS / "_ext", src / "_ext")
    (src / "index.md").write_text("# t\n\nSee {func}`tiltcopter.no_such_function`.\n")
    # conf.py finds the package beside it as in the checkout
    (tmp_path / "src").symlink_to(ROOT / "src")
    r = sphinx(src, tmp_path / "html")
    assert r.returncode != 0 and "tiltcopter.no_such_function" in r.stderr


def test_a_misspelt_generated_page_fails_the_build(tmp_path):
    src = tmp_path / "docs"
    src.mkdir()
    shutil.copy(DOCS / "conf.py", src / "conf.py")
    shutil.copytree(DOCS / "_ext", src / "_ext")
    (src / "index.md").write_text("# t\n\n```{tiltcopter-shema} vehicle\n```\n")
    (tmp_path / "src").symlink_to(ROOT / "src")
    r = sphinx(src, tmp_path / "html")
    assert r.returncode != 0 and "tiltcopter-shema" in r.stderr


def _python_blocks(page: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", (DOCS / page).read_text(), re.S)


def test_the_controller_pages_code_runs():
    import numpy as np

    blocks = _python_blocks("controllers.md")
    stepped = next(b for b in blocks if "start_flight" in b)
    gym = next(b for b in blocks if "gymnasium.make" in b)

    import tiltcopter as tc

    v = tc.Vehicle.from_preset("double-tilt")
    hover = np.r_[np.full(4, np.pi / 2), np.full(4, np.pi / 2), np.full(4, np.sqrt(v.weight / 4 / v.arrays.k))]
    ns = {"tc": tc, "v": v, "policy": lambda t, y: hover}
    exec(compile(stepped.replace("5.0", "0.2"), "controllers.md", "exec"), ns)
    assert ns["result"].t[-1] == pytest.approx(0.2) and ns["flight"].done
    ns = {}
    exec(compile(gym, "controllers.md", "exec"), ns)
    assert ns["env"].action_space.shape == (12,) and np.isfinite(ns["obs"]).all()
