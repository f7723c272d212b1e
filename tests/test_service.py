import os
import shutil
import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest


@pytest.fixture(scope="module")
def service(tiny_data, tiny_calibrated):
    from text2pos.localize import Localizer
    from text2pos.service.app import create_app

    coarse, fine, _ = tiny_calibrated  # the answers carry their confidence
    localizer = Localizer.load(tiny_data, coarse, fine)
    return localizer, create_app(localizer, tiny_data, max_points=5000)


@pytest.fixture(scope="module")
def client(service):
    from fastapi.testclient import TestClient

    return TestClient(service[1])


def description(localizer, d=0):
    return " ".join(str(h) for h in localizer.database.desc_hints[d])


def test_localize_answers(service, client):
    localizer, _ = service
    text = description(localizer, 2)
    r = client.post("/localize", json={"text": text, "k": 4})
    assert r.status_code == 200
    body = r.json()
    assert len(body["hints"]) == 6 and len(body["answers"]) == 4
    assert {"span", "text", "class", "color", "relation", "distance_m", "warning"} == set(
        body["hints"][0]
    )
    direct = localizer.localize(text, k=4)
    for got, want in zip(body["answers"], direct):
        assert got["cell_id"] == want.cell_id and got["rank"] == want.rank
        assert got["x"] == pytest.approx(want.x) and got["score"] == pytest.approx(want.score)
        assert got["p_within"] == pytest.approx(want.p_within)
        assert set(got["p_within"]) == {"5", "10"}
        x0, y0, x1, y1 = got["box"]
        assert x1 - x0 == pytest.approx(30.0) and x0 - 1 <= got["x"] <= x1 + 1


def test_maps_examples_health_docs(service, client):
    localizer, _ = service
    maps = client.get("/maps").json()["maps"]
    assert [m["scene"] for m in maps] == localizer.database.scenes
    assert all(m["extent"][0] < m["extent"][2] for m in maps)
    points = client.get(f"/maps/{maps[0]['scene']}/points").json()
    assert len(points["x_dm"]) == len(points["class_index"]) == 5000
    assert set(points["classes"]) == set(points["colors"])
    assert client.get("/maps/nowhere/points").status_code == 404
    assert len(client.get("/examples").json()["examples"]) >= 1
    assert client.get("/health").json()["status"] == "ok"
    assert client.get("/docs").status_code == 200
    assert "/localize" in client.get("/openapi.json").json()["paths"]
    page = client.get("/")
    assert page.status_code == 200 and "/static/app.js" in page.text
    assert client.get("/static/app.js").status_code == 200


@pytest.mark.parametrize(
    "body, status, message",
    [
        ({"text": ""}, 400, "empty"),
        ({"text": "hello there"}, 400, "no object recognised"),
        ({"text": "a pole to my left", "heading": "up"}, 422, "heading"),
        ({"text": "The pose is west of a gray pole. " * 70}, 422, "text"),
        ({"text": 5}, 422, "text"),
        ({"text": "The pose is west of a gray pole.", "k": 0}, 422, "k"),
        ({"text": "The pose is west of a gray pole.", "k": 101}, 422, "k"),
        ({"text": "The pose is west of a gray pole.", "k": "3"}, 422, "k"),
        ({"text": "The pose is west of a gray pole.", "k": 2.5}, 422, "k"),
        ({"k": 3}, 422, "text"),
        ({"text": "The pose is west of a gray pole.", "extra": 1}, 422, "extra"),
        ([1, 2], 422, "body"),
    ],
)
def test_bad_requests_get_4xx_json(client, body, status, message):
    r = client.post("/localize", json=body)
    assert r.status_code == status
    assert message in r.json()["error"]


def test_free_text_is_read_and_shown(client):
    text = "Facing north, there's a light grey lamp post on my left. I'm on the pavement, hmm."
    r = client.post("/localize", json={"text": text, "k": 2})
    assert r.status_code == 200
    body = r.json()
    assert body["heading"] == "north"
    lamp, pavement = body["hints"]
    assert (lamp["class"], lamp["color"], lamp["relation"]) == ("lamp", "bright-gray", "east")
    assert text[lamp["span"][0] : lamp["span"][1]] == lamp["text"]
    assert (pavement["class"], pavement["relation"]) == ("sidewalk", "on-top")
    assert [w["text"] for w in body["skipped"]] == ["hmm"]
    # the same words with the heading from the request
    r = client.post(
        "/localize", json={"text": "a lamp post on my left", "k": 2, "heading": "south"}
    )
    assert r.json()["hints"][0]["relation"] == "west"
    # a class name the tiny training hints may lack is never refused
    r = client.post("/localize", json={"text": "a purple bridge to my east", "k": 2})
    assert r.status_code == 200 and r.json()["hints"][0]["class"] == "bridge"


def test_corrected_hints_are_localized_as_given(service, client):
    from text2pos.language.reader import Hint, Reading

    localizer, _ = service
    labels = client.get("/labels").json()
    assert "building" in labels["classes"] and "pad" not in labels["classes"]
    assert labels["relations"] == ["on-top", "north", "east", "south", "west"]
    text = "There's a grey building to my east and I'm on the pavement."
    read = client.post("/localize", json={"text": text, "k": 3}).json()["hints"]
    assert [(h["class"], h["relation"]) for h in read] == [
        ("building", "west"),
        ("sidewalk", "on-top"),
    ]
    # the person says the building is to the west (they are east of it) and drops the rest
    fixed = [{**read[0], "relation": "east", "color": "dark-gray"}]
    r = client.post("/localize", json={"text": text, "k": 3, "hints": fixed})
    assert r.status_code == 200
    body = r.json()
    assert [(h["class"], h["color"], h["relation"]) for h in body["hints"]] == [
        ("building", "dark-gray", "east")
    ]
    hint = Hint(*read[0]["span"], read[0]["text"], "building", "dark-gray", "east")
    direct = localizer.answer(Reading(text, [hint]), 3)
    assert [a["cell_id"] for a in body["answers"]] == [a.cell_id for a in direct]
    assert [a["x"] for a in body["answers"]] == pytest.approx([a.x for a in direct])
    # corrections are checked like any request
    for hints, status, message in (
        ([], 400, "dropped"),
        ([{**fixed[0], "class": "car"}], 422, "class"),
        ([{**fixed[0], "relation": "left"}], 422, "relation"),
        ([{**fixed[0], "colour": "red"}], 422, "colour"),
    ):
        r = client.post("/localize", json={"text": text, "hints": hints})
        assert r.status_code == status and message in r.json()["error"], r.json()


def test_malformed_bodies(client):
    for content in (b"\xff\xfe\x00not utf-8", b"{not json", b""):
        r = client.post("/localize", content=content, headers={"Content-Type": "application/json"})
        assert r.status_code == 422 and "error" in r.json()
    r = client.post(
        "/localize", content=b"x" * 100_000, headers={"Content-Type": "application/json"}
    )
    assert r.status_code == 413


def test_concurrent_requests_agree(service, client):
    localizer, _ = service
    texts = [description(localizer, d) for d in range(8)]
    expected = [[a.cell_id for a in localizer.localize(t, k=3)] for t in texts]
    with ThreadPoolExecutor(8) as pool:
        responses = list(
            pool.map(lambda t: client.post("/localize", json={"text": t, "k": 3}), texts * 3)
        )
    for i, r in enumerate(responses):
        assert r.status_code == 200
        assert [a["cell_id"] for a in r.json()["answers"]] == expected[i % len(texts)]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server(service):
    import uvicorn

    port = _free_port()
    config = uvicorn.Config(service[1], host="127.0.0.1", port=port, log_level="warning")
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    for _ in range(100):
        if server.started:
            break
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    server.should_exit = True
    thread.join(5)


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
BEST_GUESS = "document.querySelector('#status').textContent.startsWith('Best guess')"


def test_page_in_headless_chromium(server, service, tmp_path):
    if CHROMIUM is None:
        if os.environ.get("TEXT2POS_REQUIRE_BROWSER"):
            pytest.fail("chromium is not installed (apt-get install chromium)")
        pytest.skip("Debian package chromium is not installed")
    from playwright.sync_api import sync_playwright

    localizer, _ = service
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=CHROMIUM,
            args=[
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
            ],
        )
        page = browser.new_page(viewport={"width": 1300, "height": 800})
        requests = []
        page.on("request", lambda r: requests.append(r.url))
        page.goto(server + "/")
        page.wait_for_function("document.querySelector('#status').textContent.startsWith('Ready')")
        assert page.locator("#legend span").count() >= 3
        page.fill("#text", description(localizer, 1))
        page.select_option("#k", "5")
        page.click("#submit")
        page.wait_for_function(BEST_GUESS)
        assert page.locator("#answers li.answer").count() == 5
        assert "% within 10 m" in page.locator("#status").inner_text()
        assert "% within 10 m" in page.locator("#answers li.answer").first.inner_text()
        # the map has red (top-1) marker pixels where the answer is drawn
        red = page.evaluate(
            """() => { const c = document.querySelector('#canvas');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
            let n = 0; for (let i = 0; i < d.length; i += 4)
              if (d[i] > 200 && d[i + 1] < 30 && d[i + 2] < 30) n++; return n; }"""
        )
        assert red > 50
        page.fill("#text", "")
        page.click("#submit")
        page.wait_for_selector("#status.error")
        page.fill("#text", "There's a grey building to my east, hmm, and I'm on the pavement.")
        page.click("#submit")
        page.wait_for_function(BEST_GUESS)
        assert page.locator("#answers li.answer").count() == 5
        assert page.locator("#understood mark").all_inner_texts() == ["grey building", "pavement"]
        assert page.locator("#understood s").all_inner_texts() == ["hmm"]
        assert (
            "building; you are west of it" in page.locator("#understood .said").first.inner_text()
        )

        # the person corrects the reading: the building lies to their west, the pavement
        # goes, no colour; the answers are those of the corrected hints. "localizing..."
        # is shown before each request is sent, "Best guess" after its answers are listed.
        def edit(action):
            with page.expect_response(lambda r: r.url.endswith("/localize")):
                action()
            page.wait_for_function(BEST_GUESS)

        hints = page.locator("#understood li.hint")
        edit(lambda: hints.first.locator("select[name=relation]").select_option("east"))
        assert "you are east of it" in page.locator("#understood .said").first.inner_text()
        assert "2 hints as corrected" in page.locator("#status").inner_text()
        edit(lambda: hints.nth(1).locator("button.drop").click())
        assert hints.count() == 1 and "1 hints as corrected" in page.locator("#status").inner_text()
        edit(lambda: hints.first.locator("select[name=color]").select_option(""))
        assert (
            page.locator("#understood .said")
            .first.inner_text()
            .startswith('"grey building": building; you are east of it')
        )
        from text2pos.language.reader import Hint, Reading

        text = "There's a grey building to my east, hmm, and I'm on the pavement."
        fixed = Hint(10, 23, "grey building", "building", None, "east")
        want = localizer.answer(Reading(text, [fixed]), 5)
        listed = page.locator("#answers li.answer").all_inner_texts()
        assert [t.split("cell ")[1].split(" ")[0] for t in listed] == [a.cell_id for a in want]
        shot = tmp_path / "page.png"
        page.screenshot(path=str(shot))
        browser.close()
    assert shot.stat().st_size > 20_000
    assert all(url.startswith(server) for url in requests)  # nothing from the internet
