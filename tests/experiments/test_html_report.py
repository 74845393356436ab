"""The explorable HTML report: its JSON document against the schema in docs/, its
contents against the plan and the simulations, the page self-contained, and (where a
browser is installed; required in .ci/run) the page driven in headless Chromium."""

from __future__ import annotations

import copy
import itertools
import json
import os
import re
import shutil
import time
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("torch")

from moprl.cli import main
from moprl.experiments.html_report import (
    report_document,
    report_html,
    simulated_ranks,
    write_report,
)
from moprl.learning import load_run
from moprl.planning import ParetoPath

ROOT = Path(__file__).resolve().parents[2]
SCHEMA = json.loads((ROOT / "docs" / "report-schema.json").read_text())
TASKS = ["F g | F p", "F g & G !r3", "G !start"]   # the last one cannot be satisfied


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The demo's run: the 20 small four-room subtasks at the thesis's budget, seed 0
    (its F g | F p front has three paths)."""
    from moprl.learning.train import train_run
    from moprl.subtasks import load_subtasks
    from moprl.world import load_world

    world = load_world("four-rooms")
    out = tmp_path_factory.mktemp("report") / "run"
    train_run(world, load_subtasks("small", world), out, 5000, 600, 2, seed=0)
    return out


@pytest.fixture(scope="module")
def doc(run_dir: Path) -> dict[str, Any]:
    return report_document(load_run(run_dir), TASKS, episodes=120, seed=0, command="test")


def test_document_matches_the_schema(doc: dict[str, Any]) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    validator = jsonschema.Draft202012Validator(SCHEMA)
    validator.check_schema(SCHEMA)
    embedded = _embedded(report_html(doc))
    validator.validate(embedded)
    for broken in (lambda d: d.pop("tasks"), lambda d: d.update(format="other"),
                   lambda d: d["tasks"][0]["front"][0].update(success=1.5),
                   lambda d: d["world"].update(walls=["#x#"]),
                   lambda d: d["tasks"][0]["simulated"].update({"0": {}})):
        bad = copy.deepcopy(embedded)
        broken(bad)
        with pytest.raises(jsonschema.ValidationError):
            validator.validate(bad)


def test_document_is_the_plan_and_its_simulations(doc: dict[str, Any], run_dir: Path) -> None:
    from moprl.pipeline import plan_task, run_model

    run = load_run(run_dir)
    model = run_model(run)
    first, avoid, unsat = doc["tasks"]
    plan = plan_task(run, "F g | F p", model)
    assert [(p["success"], p["cost"], tuple(p["subtasks"])) for p in first["front"]] == \
        [(p.success, p.cost, p.subtasks) for p in plan.paths]
    assert len(first["front"]) >= 2
    assert first["front"][first["picked"] - 1]["subtasks"] == list(plan.safest().subtasks)
    assert first["automaton"] == {"states": plan.dfa.num_states,
                                  "letters": len(plan.dfa.alphabet), "class": plan.dfa.kind}
    for task in (first, avoid):
        assert sorted(task["simulated"], key=int) == [str(r["rank"]) for r in task["front"]]
        for rank, sim in task["simulated"].items():
            rep = sim["report"]
            assert rep["path"] == task["front"][int(rank) - 1]["subtasks"]
            m = rep["measured"]
            assert m["episodes"] == 120
            lost = sum(sum(f.values()) for f in sim["stage_failures"])
            assert lost == m["episodes"] - m["successes"]          # every failure placed
            assert [s["subtask"] for s in rep["stages"]] == rep["path"]
            ep = sim["episode"]
            assert ep["frames"][0]["agent"] == doc["world"]["start"]
            assert len(ep["frames"][0]["obstacles"]) == doc["world"]["obstacles"]
            assert ep["success"] == (ep["cause"] is None)
    assert unsat["satisfiable"] is False and unsat["front"] == [] and unsat["explanation"]
    names = {s["name"]: s for s in doc["subtasks"]}
    for s in names.values():                 # routes go cell by cell, start to goal
        route = s["route"]
        assert route[0] == s["start"] and route[-1] == s["goal"]
        assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in itertools.pairwise(route))


def _embedded(page: str) -> dict[str, Any]:
    match = re.search(r'<script type="application/json" id="moprl-data">(.*?)</script>', page,
                      re.DOTALL)
    assert match is not None
    return json.loads(match.group(1))


def test_page_is_self_contained_and_small(doc: dict[str, Any], tmp_path: Path) -> None:
    out = tmp_path / "r.html"
    size = write_report(doc, out)
    page = out.read_text()
    assert size == len(page.encode()) and size < 400_000
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", page)   # nothing loaded
    assert "http://" not in page.replace("http://www.w3.org/2000/svg", "")
    data = page.split('id="moprl-data">', 1)[1].split("</script>", 1)[0]
    assert "</" not in data
    evil = copy.deepcopy(doc)
    evil["command"] = "</script><script>alert(1)</script>"
    assert _embedded(report_html(evil))["command"] == evil["command"]


#: Strings a user may choose that once broke the page: a comment-script opener (the
#: rest of the file, report.js too, became text), a placeholder (report.js pasted into
#: the title), an entity, a closing tag.
EVIL = ['<!--<script>', '{{SCRIPT}}', '&amp;{{DATA}}', '</script><b>x</b>']


def _evil(doc: dict[str, Any]) -> dict[str, Any]:
    """``doc`` with the evil strings in every place a user names: a task (as a quoted
    atom), the world's name, a subtask's name, the command."""
    evil = copy.deepcopy(doc)
    for task in evil["tasks"]:
        task["task"] = task["task"] + ' | "' + "".join(EVIL) + '"'
    evil["world"]["name"] = "".join(EVIL)
    evil["subtasks"][0]["name"] = "".join(EVIL)
    evil["command"] = "moprl report -o " + "".join(EVIL)
    return evil


def test_no_user_string_breaks_the_page(doc: dict[str, Any]) -> None:
    evil = _evil(doc)
    page = report_html(evil)
    data = page.split('id="moprl-data">', 1)[1].split("</script>", 1)[0]
    assert "<" not in data and ">" not in data
    assert _embedded(page) == json.loads(json.dumps(evil))       # the strings intact
    assert page.count(_asset_text("report.js")) == 1               # the script once
    title = page.split("<title>", 1)[1].split("</title>", 1)[0]
    assert "{{SCRIPT}}" in title and "&lt;!--&lt;script&gt;" in title and "<" not in title
    assert "function" not in title


def _asset_text(name: str) -> str:
    return (ROOT / "src" / "moprl" / "experiments" / "report_assets" / name).read_text()


def test_simulated_ranks() -> None:
    def front(n: int, best: int) -> list[ParetoPath]:
        return [ParetoPath(0.99 if i + 1 == best else 0.5, float(i), ("a",), (), ())
                for i in range(n)]
    assert simulated_ranks(front(5, 5), 12) == [1, 2, 3, 4, 5]
    assert simulated_ranks(front(5, 3), 1) == [3]                  # the safest alone
    assert simulated_ranks(front(5, 3), 3) == [1, 3, 5]
    picked = simulated_ranks(front(100, 37), 12)
    assert len(picked) == 12 and picked == sorted(set(picked))
    assert {1, 37, 100} <= set(picked)


def test_cli_report(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "report.html"
    assert main(["report", str(run_dir), "F g", "-o", str(out), "--episodes", "40",
                 "--simulate", "1"]) == 0
    assert "wrote" in capsys.readouterr().out
    doc = _embedded(out.read_text())
    assert doc["settings"]["episodes"] == 40 and len(doc["tasks"][0]["simulated"]) == 1
    mine = tmp_path / "mine.html"
    mine.write_text("my notes")
    assert main(["report", str(run_dir), "F g", "-o", str(mine)]) == 2
    assert mine.read_text() == "my notes"


# ------------------------------------------------------------------ in a real browser
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def browser() -> Any:
    required = os.environ.get("MOPRL_REQUIRE_BROWSER") == "1"
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        if required:
            raise
        pytest.skip("playwright is not installed (pip install playwright)")
    if CHROMIUM is None:
        if required:
            raise RuntimeError("MOPRL_REQUIRE_BROWSER=1 but no chromium on PATH")
        pytest.skip("no chromium installed (apt-get install chromium)")
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


def _open(browser: Any, path: Path, width: int = 1280, height: int = 800) -> tuple[Any, list]:
    page = browser.new_page(viewport={"width": width, "height": height})
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(path.as_uri())
    return page, errors


@pytest.mark.browser
def test_page_in_chromium(browser: Any, doc: dict[str, Any], tmp_path: Path) -> None:
    out = tmp_path / "report.html"
    write_report(doc, out)
    page, errors = _open(browser, out)
    task = doc["tasks"][0]
    picked = task["picked"]
    assert page.locator("#front .point").count() == len(task["front"])
    assert page.locator("#app").get_attribute("data-selected") == str(picked)
    boxes = {s: page.locator(s).bounding_box() for s in (
        "#front-panel", "#plan-panel", "#map-panel", "#info-panel", ".table-box",
        "#guarantees", "#plan-path", "#map")}
    other = next(r["rank"] for r in task["front"] if r["rank"] != picked)
    path = task["front"][other - 1]["subtasks"]
    page.locator(f'#front .point[data-rank="{other}"]').click()
    assert page.locator("#map-path").get_attribute("data-rank") == str(other)
    assert page.locator("#plan-path").inner_text().endswith(" \u2192 ".join(path))
    rows = page.locator("#subtask-table tbody tr td:nth-child(2)").all_inner_texts()
    assert rows == path
    drawn = page.locator("#map-path polyline").evaluate_all(
        "els => els.map(e => e.getAttribute('data-subtask'))")
    assert drawn == path
    for sel, box in boxes.items():             # no layout shift on selection
        assert page.locator(sel).bounding_box() == box, sel
    page.locator("#play").click()
    page.wait_for_timeout(700)
    step = int(page.locator("#frame-label").inner_text().split()[1])
    assert step >= 3
    assert page.locator("#map-agents .agent").count() == 1
    assert page.locator("#map-agents .obstacle").count() == doc["world"]["obstacles"]
    page.locator(f'#front .point[data-rank="{other}"]').focus()
    page.keyboard.press("ArrowLeft" if other > 1 else "ArrowRight")
    moved = page.locator("#app").get_attribute("data-selected")
    assert moved == str(other - 1 if other > 1 else other + 1)
    page.locator("#tasks button").nth(2).click()          # the unsatisfiable task
    assert "No subtask sequence" in (page.locator("#front").text_content() or "")
    page.screenshot(path=str(tmp_path / "report.png"))
    assert (tmp_path / "report.png").stat().st_size > 10_000
    assert errors == []
    narrow, errors = _open(browser, out, 560, 900)          # a narrow window: no overflow
    assert narrow.evaluate("document.documentElement.scrollWidth") <= 560
    assert errors == []


@pytest.mark.browser
def test_user_strings_leave_the_page_working(browser: Any, doc: dict[str, Any],
                                            tmp_path: Path) -> None:
    evil = _evil(doc)
    out = tmp_path / "evil.html"
    write_report(evil, out)
    page, errors = _open(browser, out)
    task = evil["tasks"][0]
    assert page.locator("#front .point").count() == len(task["front"])   # the app ran
    assert page.title() == "moprl report: " + ", ".join(t["task"] for t in evil["tasks"])
    assert page.locator("b").count() == 0                    # no markup from the data
    page.locator("#tasks button").nth(1).click()
    assert page.locator("#front .point").count() == len(evil["tasks"][1]["front"])
    assert errors == []


@pytest.mark.browser
def test_a_thousand_path_front_loads_without_lag(browser: Any, doc: dict[str, Any],
                                                 tmp_path: Path) -> None:
    big = copy.deepcopy(doc)
    task = big["tasks"][0]
    template = task["front"][0]
    task["front"] = [{**template, "rank": i + 1, "cost": 10.0 + i * 0.05,
                      "success": 0.5 + 0.49 * i / 999, "choice": None} for i in range(1000)]
    task["picked"] = 1000
    task["simulated"] = {"1": doc["tasks"][0]["simulated"]["1"]}
    out = tmp_path / "big.html"
    write_report(big, out)
    t0 = time.perf_counter()
    page, errors = _open(browser, out)
    assert page.locator("#front .point").count() == 1000
    loaded = time.perf_counter() - t0
    t1 = time.perf_counter()
    page.locator('#front .point[data-rank="500"]').dispatch_event("click")  # dense: no gap
    assert page.locator("#app").get_attribute("data-selected") == "500"
    clicked = time.perf_counter() - t1
    assert loaded < 5.0 and clicked < 1.0, (loaded, clicked)
    assert errors == []


def test_demo_html(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``moprl demo --html`` (its run reused: the module's run is the demo's) writes the
    report of the five tasks beside the plots and names it."""
    out = tmp_path / "demo"
    shutil.copytree(run_dir, out / "run", ignore=shutil.ignore_patterns(".moprl.lock"))
    assert main(["demo", "--out", str(out), "--episodes", "60", "--html"]) == 0
    text = capsys.readouterr().out
    assert f"report: {out / 'report.html'}" in text
    doc = _embedded((out / "report.html").read_text())
    from moprl.defaults import FOUR_ROOM_TASKS

    assert [t["task"] for t in doc["tasks"]] == list(FOUR_ROOM_TASKS)
    assert doc["settings"]["episodes"] == 60


# ------------------------------------------------------------------ other domains
@pytest.fixture(scope="module")
def rooms_doc(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The report of a rooms run trained from the command line's path: two doors of the
    9 rooms (a picture: rooms, doors, centres, the trajectory)."""
    from moprl.domains.registry import DomainSource, make_domain
    from moprl.learning.domain import train_domain
    from moprl.learning.domain_run import open_run

    source = DomainSource("rooms9", {"only": ["c00->c01", "c01->c02"]})
    out = tmp_path_factory.mktemp("rooms") / "run"
    train_domain(make_domain(source), out, 6000, 0, episodes=60, source=source)
    return report_document(open_run(out), ["F (c01 & F c02)", "G !c00"], episodes=40)


@pytest.fixture(scope="module")
def corridor_doc(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The report of the from-scratch corridor (no picture: the trace of letters)."""
    from moprl.learning.domain import train_domain
    from tests.domains.test_examples import example

    run = train_domain(example("corridor").Corridor(),
                       tmp_path_factory.mktemp("corridor") / "run", 300, 0, episodes=40)
    return report_document(run, ["F (a & F b)"], episodes=40)


def test_domain_documents_match_the_schema(rooms_doc: dict[str, Any],
                                           corridor_doc: dict[str, Any]) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    validator = jsonschema.Draft202012Validator(SCHEMA)
    for d in (rooms_doc, corridor_doc):
        validator.validate(_embedded(report_html(d)))
        assert d["world"] is None and d["domain"]["atoms"]
    assert rooms_doc["domain"]["source"] == {"spec": "rooms9",
                                             "args": {"only": ["c00->c01", "c01->c02"]}}
    kinds = [sh["kind"] for sh in rooms_doc["scene"]["shapes"]]
    assert kinds.count("room") == 9 and kinds.count("door") == 9 and kinds.count("region") == 9
    assert corridor_doc["scene"] is None and corridor_doc["domain"]["source"] is None
    task = rooms_doc["tasks"][0]
    assert task["front"][0]["subtasks"] == ["c00->c01", "c01->c02"]
    sim = task["simulated"]["1"]
    ep = sim["episode"]
    assert len(ep["frames"]) == ep["steps"] + 1
    assert ep["frames"][0]["letters"] == ["c00"]        # every episode starts in c00
    first = ep["frames"][0]["point"]
    assert 3 <= first[0] <= 5 and 3 <= first[1] <= 5     # inside room (0, 0)'s centre
    if ep["success"]:
        assert ep["frames"][-1]["letters"] == ["c02"]
    route = {s["name"]: s["route"] for s in rooms_doc["subtasks"]}
    assert route["c00->c01"] == [[4.0, 4.0], [14.0, 4.0]]
    assert not rooms_doc["tasks"][1]["satisfiable"]     # G !c00: the start is c00
    cor = corridor_doc["tasks"][0]["simulated"]["1"]["episode"]
    assert all("point" not in f for f in cor["frames"])
    letters = [tuple(f["letters"]) for f in cor["frames"]]
    assert letters[0] == () and (("a",) in letters) and (not cor["success"]
                                                         or letters[-1] == ("b",))


@pytest.mark.browser
def test_domain_pages_in_chromium(browser: Any, rooms_doc: dict[str, Any],
                                  corridor_doc: dict[str, Any], tmp_path: Path) -> None:
    for name, d in (("rooms", rooms_doc), ("corridor", corridor_doc)):
        out = tmp_path / f"{name}.html"
        write_report(d, out)
        page, errors = _open(browser, out)
        task = d["tasks"][0]
        assert page.locator("#front .point").count() == len(task["front"])
        drawn = page.locator("#map-path polyline").evaluate_all(
            "els => els.map(e => e.getAttribute('data-subtask'))")
        assert drawn == task["front"][0]["subtasks"]
        info = page.locator("#info").inner_text()
        assert "domain" in info and d["domain"]["name"] in info
        if name == "rooms":
            assert page.locator("#map-base .room").count() == 9
            assert page.locator("#map-agents .agent").count() == 1
        assert "Letters read: {" in page.locator("#episode-note").inner_text()
        page.locator("#play").click()
        page.wait_for_timeout(500)
        label = page.locator("#frame-label").inner_text()
        assert int(label.split()[1]) >= 2 and ": {" in label
        if len(d["tasks"]) > 1:
            page.locator("#tasks button").nth(1).click()
            assert "No subtask sequence" in (page.locator("#front").text_content() or "")
        page.screenshot(path=str(tmp_path / f"{name}.png"))
        assert errors == [], name


def test_cli_report_of_a_domain_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``moprl report`` opens a domain's run like plan and run (a user's entry point named
    again with --domain)."""
    import sys

    (tmp_path / "moprl_test_report_domain.py").write_text(
        "from moprl.domains.rooms import LAYOUTS, RoomsDomain\n"
        "def make(only=None):\n"
        "    return RoomsDomain(LAYOUTS['rooms9'], longest=1, only=only)\n")
    sys.path.insert(0, str(tmp_path))
    try:
        run = tmp_path / "run"
        spec = "moprl_test_report_domain:make"
        assert main(["train", spec, "--domain-arg", 'only=["c00->c01"]', "--steps", "3000",
                     "--episodes", "40", "--workers", "1", "--out", str(run), "--json"]) == 0
        capsys.readouterr()
        out = tmp_path / "r.html"
        assert main(["report", str(run), "F c01", "-o", str(out), "--episodes", "20"]) == 2
        assert "name the entry point" in capsys.readouterr().err
        status = main(["report", str(run), "F c01", "-o", str(out), "--episodes", "20",
                       "--domain", spec, "--json"])
        doc = json.loads(capsys.readouterr().out)
        assert doc["domain"]["source"]["spec"] == spec and out.is_file()
        assert status == (0 if doc["tasks"][0]["satisfiable"] else 1)
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("moprl_test_report_domain", None)
