"""The documentation site as a reader sees it: `mkdocs build --strict` (a broken
cross-reference or link fails it), an API entry and a docstring for every public name, the
site's internal links, and two pages opened in headless Chromium with screenshots.

The build runs once per module (about 10 s: the notebooks are rendered from their stored
outputs, never executed here).  Screenshots go to ``$COSSERAT_JAX_SCREENSHOTS`` when set,
else to pytest's temporary directory.
"""

import functools
import html.parser
import http.server
import importlib
import inspect
import os
import pathlib
import re
import shutil
import subprocess
import sys
import threading
import urllib.parse

import jax.numpy as jnp
import pytest

import cosserat_jax as cj
from helpers import REPO

API = REPO / "docs" / "api"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    run = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
                         cwd=REPO, capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, "mkdocs build --strict failed:\n" + "\n".join(
        line for line in run.stderr.splitlines() if "WARNING" in line or "ERROR" in line or "Error" in line)
    return out


def _api_entries():
    return set(re.findall(r"^::: (cosserat_jax[\w.]*)", "".join(p.read_text() for p in API.glob("*.md")), re.M))


def test_every_public_name_has_an_api_entry(site):
    entries = _api_entries()
    missing = [n for n in cj.__all__ if f"cosserat_jax.{n}" not in entries]
    assert not missing, f"no API entry for {missing}"
    # and the entry rendered: mkdocstrings gives each object an anchor with its full path
    pages = "".join(p.read_text() for p in (site / "api").rglob("index.html"))
    unrendered = [e for e in entries if f'id="{e}"' not in pages]
    assert not unrendered, f"API entries that did not render: {unrendered}"


def test_every_public_name_has_a_docstring():
    # as mkdocstrings reads them (griffe, from the source): a constant's docstring is the
    # string literal after its assignment, which Python itself does not keep
    import griffe

    pkg = griffe.load("cosserat_jax", search_paths=[str(REPO)], resolve_aliases=True,
                      resolve_external=False)
    names = [f"cosserat_jax.{n}" for n in cj.__all__] + sorted(_api_entries())
    missing = []
    for name in dict.fromkeys(names):
        obj = pkg[name.removeprefix("cosserat_jax.")]
        if obj.docstring is None or not obj.docstring.value.strip():
            missing.append(name)
        # griffe resolves a name to a submodule of the same name before the object its
        # package imports (`_dynamics.simulate` was both): the entry would show the module
        parent, attr = name.rsplit(".", 1)
        runtime = getattr(importlib.import_module(parent), attr, None)
        is_module = inspect.ismodule(runtime) if runtime is not None else inspect.ismodule(importlib.import_module(name))
        assert obj.is_module == is_module, f"{name} resolves to {obj.kind.value} {obj.path}"
    assert not missing, f"public names without a docstring: {missing}"


class _Links(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.links = []

    def handle_starttag(self, tag, attrs):
        for key, value in attrs:
            if key in ("href", "src") and value:
                self.links.append(value)


def test_internal_links_of_the_built_site_resolve(site):
    broken = []
    for page in site.rglob("*.html"):
        parser = _Links()
        parser.feed(page.read_text())
        for link in parser.links:
            url = urllib.parse.urlparse(link)
            if url.scheme or url.netloc or link.startswith(("#", "mailto:", "data:")):
                continue
            path = urllib.parse.unquote(url.path)
            # 404.html links from the site root (mkdocs writes it so for any URL)
            target = (site / path.lstrip("/") if path.startswith("/") else page.parent / path).resolve()
            if target.is_dir():
                target = target / "index.html"
            if not target.exists():
                broken.append(f"{page.relative_to(site)} -> {link}")
    assert not broken, "broken internal links:\n" + "\n".join(broken[:20])


def _chromium():
    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


@pytest.fixture(scope="module")
def served(site):
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(site))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()


@pytest.mark.parametrize("page, expected", [("", "A first rod in five minutes"),
                                            ("api/statics_dynamics/", "solve_equilibrium")])
def test_pages_render_in_headless_chromium(served, page, expected, tmp_path):
    browser = _chromium()
    if browser is None:
        # the one optional system package: CI's .ci/run installs it with apt-get; a developer
        # machine without it still runs every other check of the site
        pytest.skip("Chromium is not installed (Debian: apt-get install chromium; .ci/run installs it)")
    shots = pathlib.Path(os.environ.get("COSSERAT_JAX_SCREENSHOTS", tmp_path))
    shots.mkdir(parents=True, exist_ok=True)
    png = shots / f"{page.strip('/').replace('/', '_') or 'home'}.png"
    flags = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1280,1000", "--hide-scrollbars"]
    url = f"{served}/{page}"
    dom = subprocess.run(flags + ["--dump-dom", url], capture_output=True, text=True, timeout=120)
    assert dom.returncode == 0 and expected in dom.stdout, f"{url}: {expected!r} not in the rendered page"
    shot = subprocess.run(flags + [f"--screenshot={png}", url], capture_output=True, text=True, timeout=120)
    assert shot.returncode == 0 and png.exists(), shot.stderr[-2000:]
    import matplotlib.image

    img = matplotlib.image.imread(png)
    assert img.shape[:2] == (1000, 1280)
    # a rendered page, not a blank one: the theme's header bar and text give many distinct colours
    assert img[..., :3].std() > 0.05 and len({tuple(p) for p in img[::20, ::20, :3].reshape(-1, 3).tolist()}) > 20


def test_the_site_quickstart_is_the_readmes():
    # the README's quickstart runs verbatim (test_static.py); the site's getting-started page
    # shows the same block
    def block(text):
        return text.split("## Quickstart", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]

    assert block((REPO / "docs" / "index.md").read_text()) == block((REPO / "README.md").read_text())


@pytest.mark.parametrize("page", ["guides/statics.md", "guides/stability.md", "guides/sweeps.md",
                                  "guides/problem_files.md", "guides/contact.md"])
def test_guide_examples_run(page, tmp_path, monkeypatch):
    # the self-contained examples of the how-to guides, in one namespace per page, as a reader
    # pastes them (from the repository root: the problem-file guide reads docs/examples)
    blocks = re.findall(r"```python\n(.*?)```", (REPO / "docs" / page).read_text(), re.S)
    assert blocks, f"{page} has no example"
    monkeypatch.chdir(REPO)
    ns = {"__name__": "__main__"}
    for i, block in enumerate(blocks):
        exec(compile(block, f"{page}[{i}]", "exec"), ns)  # noqa: S102 (the page's own code)
    # each example ends with an equilibrium (or a batch of them) that converged
    sols = [v for v in ns.values() if isinstance(v, cj.StaticSolution)]
    assert sols and all(bool(jnp.all(s.converged)) for s in sols)
