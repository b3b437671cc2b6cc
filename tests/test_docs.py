"""The documentation: the site builds clean, its links hold, the README lands.

The site (``docs/``, Sphinx with MyST, autodoc and sphinx-argparse) is built
once, into a temporary folder, with warnings as errors; every relative link
and every ``#anchor`` of the HTML it produces must resolve, and no page may
load an asset from a network. The README is a landing page: at most 300
lines, its Quick start lines for CI, its links into ``docs/`` resolving, its
library example running as printed, and every ``robust-ctrl`` command of it
and of the docs writing its files under ``out/``.

The build is not nitpicky (``-n``): without intersphinx (no network) every
numpy, Pinocchio or standard-library type in a signature is an unresolved
reference, and so are the docstrings' references to modules and constants
outside the wings' public faces, which the reference does not document.
"""

from __future__ import annotations

import importlib
import re
import shlex
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = ROOT / "README.md"
#: The options with which a command names a file it writes.
OUTPUT_OPTIONS = ("--out", "--json", "--csv", "--replay", "--log", "--plot")
#: Where README and docs commands write (ignored by git).
OUTPUT_FOLDER = "out/"
#: The wings whose public face (``__all__``) the API reference documents, by
#: the page that documents them.
WINGS = (
    "errors",
    "native",
    "model",
    "robots",
    "reference",
    "engine",
    "design",
    "controllers",
    "analysis",
    "closed_loop",
    "campaign",
    "robustness",
    "paper",
    "mujoco",
)


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The site as ``sphinx-build -W --keep-going`` builds it: its HTML folder."""
    out = tmp_path_factory.mktemp("site")
    html = out / "html"
    command = [
        sys.executable,
        "-m",
        "sphinx",
        "-W",
        "--keep-going",
        "-q",
        "-b",
        "html",
        "-d",
        str(out / "doctrees"),
        str(DOCS),
        str(html),
    ]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr + result.stdout
    return html


class _Page(HTMLParser):
    """The anchors a page defines and the links it holds."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.links: list[tuple[str, str]] = []  # (tag, url)
        self.assets: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        values = {k: v for k, v in attrs if v is not None}
        if "id" in values:
            self.ids.add(values["id"])
        if tag == "a" and "name" in values:
            self.ids.add(values["name"])
        if tag == "a" and "href" in values:
            self.links.append((tag, values["href"]))
        for attr in ("src", "href"):
            if tag in ("link", "script", "img", "iframe", "source") and attr in values:
                self.assets.append(values[attr])
                self.links.append((tag, values[attr]))


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def test_the_site_builds_with_every_internal_link_and_anchor_resolving(site):
    pages = {p.resolve(): _parse(p) for p in site.rglob("*.html")}
    assert len(pages) > 30  # every guide and wing page is there
    broken = []
    for path, page in pages.items():
        for tag, url in page.links:
            parts = urlsplit(url)
            if parts.scheme or url.startswith("//"):
                # an external link is a reader's choice; an asset would load
                # from a network, and the site must work offline
                if tag != "a":
                    broken.append(f"{path.name}: remote asset {url}")
                continue
            target = path if not parts.path else (path.parent / unquote(parts.path))
            if parts.path.endswith("/"):
                target = target / "index.html"
            target = target.resolve()
            if not target.exists():
                broken.append(f"{path.relative_to(site)}: {url} (no file)")
                continue
            if parts.fragment and target.suffix == ".html":
                ids = pages[target].ids if target in pages else _parse(target).ids
                if unquote(parts.fragment) not in ids:
                    broken.append(f"{path.relative_to(site)}: {url} (no anchor)")
    assert not broken, "\n".join(broken)


def test_every_public_name_of_every_wing_is_documented(site):
    import robust_ctrl

    ids: set[str] = set()
    for page in (site / "api").glob("*.html"):
        ids |= _parse(page).ids
    named = {i.rsplit(".", 1)[-1] for i in ids if i.startswith("robust_ctrl.")}
    missing = []
    for wing in WINGS:
        module = importlib.import_module(f"robust_ctrl.{wing}")
        names = getattr(module, "__all__", None) or [
            n
            for n, v in vars(module).items()
            if not n.startswith("_")
            and getattr(v, "__module__", None) == module.__name__
        ]
        missing += [f"robust_ctrl.{wing}.{n}" for n in names if n not in named]
    missing += [
        f"robust_ctrl.{n}"
        for n in robust_ctrl.__all__
        if not n.startswith("__") and n not in named
    ]
    assert not missing, missing


def test_the_cli_reference_holds_every_command_and_option(site):
    from robust_ctrl.cli.main import build_parser

    cli = (site / "cli.html").read_text(encoding="utf-8")
    ids = _parse(site / "cli.html").ids
    _, commands = build_parser()
    for name, parser in commands.items():
        # its section's anchor (sphinx-argparse 0.6 prefixes the program)
        assert {name, f"robust-ctrl-{name}"} & ids, name
        for action in parser._actions:  # argparse offers no public list
            for option in action.option_strings:
                assert option in cli, (name, option)


def test_the_readme_is_a_landing_page_with_the_lines_ci_reads():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 300, len(lines)
    for comment in ("# main job", "# tests"):
        at = lines.index(comment)
        assert lines[at + 1].startswith(".venv/bin/python -c "), lines[at + 1]
    assert any(line.startswith("# set-up") for line in lines)
    assert "| IAE (rad s" in README.read_text(encoding="utf-8")


def test_the_readme_links_into_docs_resolve(site):
    text = README.read_text(encoding="utf-8")
    links = re.findall(r"\]\((docs/[^)\s]+)\)", text)
    assert len(links) >= 15, links  # one per page it sends a reader to
    for link in links:
        path, _, anchor = link.partition("#")
        assert (ROOT / path).is_file(), link
        if anchor:
            built = site / Path(path).relative_to("docs").with_suffix(".html")
            assert anchor in _parse(built).ids, link


def test_the_readme_example_runs_as_printed(tmp_path):
    text = README.read_text(encoding="utf-8")
    section = text[text.index("## A first run") :]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    assert code is not None
    assert len(code.group(1).splitlines()) <= 15
    result = subprocess.run(
        [sys.executable, "-c", code.group(1)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    # what its comment says it prints: the verdict, then one error per joint
    verdict, *errors = result.stdout.split("\n", 1)
    assert verdict == "pass", result.stdout
    values = [float(v) for v in re.findall(r"\d\.\d+e[-+]\d+", errors[0])]
    assert len(values) == 6 and max(values) < 5e-2, errors


def _code_blocks(text: str) -> tuple[list[str], str]:
    """The fenced blocks' lines (continuations joined), and the text without them."""
    lines = []
    for block in re.findall(r"```[^\n]*\n(.*?)```", text, re.S):
        lines += block.replace("\\\n", " ").splitlines()
    return lines, re.sub(r"```[^\n]*\n.*?```", "", text, flags=re.S)


def _written_paths(command: str) -> list[str]:
    """The values ``command`` gives its output options (placeholders left out)."""
    try:
        words = shlex.split(command, comments=True)
    except ValueError:
        words = command.split()
    values = []
    for at, word in enumerate(words):
        option, equal, value = word.partition("=")
        if option not in OUTPUT_OPTIONS:
            continue
        if not equal:
            if at + 1 == len(words):
                continue
            value = words[at + 1]
        if value != "-" and value.startswith("-"):
            continue  # the option is a flag here, or a placeholder sentence
        if re.match(r"[A-Z]+\b", value):
            continue  # FILE, DIR, PATH: a placeholder, not a path
        values.append(value)
    return values


def test_every_documented_command_writes_under_out():
    sources = [
        README,
        *sorted(p for p in DOCS.rglob("*.md") if "_build" not in p.parts),
    ]
    wrong = []
    for source in sources:
        lines, prose = _code_blocks(source.read_text(encoding="utf-8"))
        commands = [line for line in lines if "robust-ctrl " in line]
        commands += [
            span
            for span in re.findall(r"`([^`\n]+)`", prose)
            if any(option in span.split() for option in OUTPUT_OPTIONS)
            or "robust-ctrl " in span
        ]
        for command in commands:
            for value in _written_paths(command):
                if value != "-" and not value.startswith(OUTPUT_FOLDER):
                    wrong.append(
                        f"{source.relative_to(ROOT)}: {command!r} writes {value}"
                    )
    assert not wrong, "\n".join(wrong)
