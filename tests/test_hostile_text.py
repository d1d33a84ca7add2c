"""User text is neutralised where it lands: a script-injecting vehicle name runs nothing in a real
browser (headless Chromium), shows as plain text in figures (no mathtext) and keeps JSON valid."""

import json
import shutil

import numpy as np
import pytest

import tiltcopter as tc
from tiltcopter import figures
from tiltcopter.replay import replay_data, write_replay
from tiltcopter.scenario import PaperManoeuvre

HOSTILE = ('</script><script>window.__pwned = 1</script><img src=x onerror="window.__pwned = 2">'
           '<!-- &amp; $\\frac{1}{$ ${x}` \u00e9')
V = tc.Vehicle.from_preset("double-tilt").replace(name=HOSTILE)


def flight(T=40):
    ref = PaperManoeuvre(0.5).sample(0.25)
    x = np.zeros((len(ref.t), 13))
    x[:, 0:3], x[:, 3:7] = ref.p_W, ref.q_WB
    a = np.full((len(ref.t), 4), np.pi / 2)
    return ref, x, a


def test_replay_page_runs_no_injected_code_in_chromium(tmp_path):
    from playwright.sync_api import sync_playwright

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, "the replay test needs Debian's chromium (apt-get install chromium)"
    ref, x, a = flight()
    page_file = write_replay(tmp_path / "replay.html", replay_data(V, ref.t, x, a, a, ref.p_W), title=f"{V.name}: test")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=["--no-sandbox", "--disable-gpu"])
        try:
            page = browser.new_page()
            dialogs, errors = [], []
            page.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(page_file.as_uri())
            page.wait_for_load_state("load")
            page.wait_for_timeout(200)     # an injected onerror handler fires after the image fails
            result = page.evaluate("""() => ({
                pwned: window.__pwned === undefined ? null : window.__pwned,
                scripts: document.scripts.length,
                imgs: document.images.length,
                title: document.title,
                bold: document.querySelector('#bar b')?.textContent ?? null,
                label: document.getElementById('label')?.textContent ?? null,
            })""")
        finally:
            browser.close()
    assert result["pwned"] is None and not dialogs and not errors
    assert result["scripts"] == 2 and result["imgs"] == 0
    assert result["title"] == f"{HOSTILE}: test"
    assert result["bold"] == f"{HOSTILE}: test"           # shown as text, exactly
    assert result["label"].endswith(HOSTILE)                # the page's own script drew it, as text


def test_figure_titles_are_literal_text(tmp_path):
    ref, x, _ = flight()
    title = "$\\frac{1}{$ and $\\undefined$ " + V.name
    a, p = figures.plot_flight(tmp_path / "a.png", tmp_path / "p.png", ref, x, title=title)
    assert a.stat().st_size > 0 and p.stat().st_size > 0
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots()
    t = ax.set_title(figures.plain(title))
    shown, math = t._preprocess_math(t.get_text())
    plt.close(fig)
    assert shown == title and math is False


@pytest.mark.parametrize("name", ['"}, {"pwned": true, "x": "', "\\u0000 \u00e9 \u4e2d \U0001F681", "=cmd|' /C calc'!A0"])
def test_names_keep_json_strict(name):
    v = tc.Vehicle.from_preset("double-tilt").replace(name=name)
    from tiltcopter.files import dumps
    text = dumps({"vehicle": v.name})
    assert json.loads(text) == {"vehicle": name} and text.isascii()


@pytest.mark.parametrize("name", ["a\x1b[31mred", "line\nbreak", "nul\x00", "bidi\u202e", "para\u2029"])
def test_control_characters_in_names_refused(name):
    with pytest.raises(tc.DescriptionError, match="control character"):
        tc.Vehicle.from_preset("double-tilt").replace(name=name)


def test_every_figure_shows_user_text_literally(tmp_path, monkeypatch):
    """Whatever a figure function does with a name (title, legend, panel title), no text of the
    saved figure starts mathtext; a figure's own log-axis tick labels keep theirs."""
    seen = []
    orig = figures._literal

    def spy(fig):
        orig(fig)
        for ax in fig.axes:
            for t in [ax.title, ax.xaxis.label, ax.yaxis.label, *(ax.get_legend().get_texts() if ax.get_legend() else [])]:
                seen.append((t.get_text(), t._preprocess_math(t.get_text())[1]))
        seen.extend((t.get_text(), t._preprocess_math(t.get_text())[1]) for t in fig.texts)
    monkeypatch.setattr(figures, "_literal", spy)
    name = "$\\frac{1}{2}$ quad"          # two dollars: mathtext unless neutralised
    t = np.linspace(0, 1, 20)
    figures.plot_clearance(tmp_path / "c.png", t, [0.01 + 0 * t], [name], [t], title=name)
    figures.plot_rms_sweep(tmp_path / "r.png", [{"roll_deg": 10.0 * i, "stable": True, "setup": name,
                                                 **{f"rms_{ph}_{k}": 1e-3 for ph in ("roll", "translate")
                                                    for k in ("roll", "pitch", "yaw", "x", "y", "z")}}
                                                for i in range(3)], ("roll", "pitch", "yaw"), "mrad", 1e3, title=name)
    shown = [s for s, _ in seen if "frac" in s]
    assert shown and all(not math for s, math in seen if "frac" in s)
