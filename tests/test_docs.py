"""The README and the pages under docs/: every relative link resolves (the file, and the heading an
``#anchor`` names), and every ``egohtr-rl`` command they show exists, with the options it is shown
with, in the parser that ``egohtr-rl --help`` prints."""

from __future__ import annotations

import argparse
import re
import unicodedata
from pathlib import Path

import pytest

from tests.conftest import REPO

PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
FENCE = re.compile(r"^(```|~~~)")
# [text](target) and ![alt](target); the text may hold one level of brackets (an image in a link)
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
CODE_SPAN = re.compile(r"(`+)(.+?)\1", re.DOTALL)
NAMES = r"[a-z][a-z0-9-]*(?:\|[a-z][a-z0-9-]*)*"  # a command, or several joined by |
COMMAND = re.compile(rf"(?<![\w/.-])egohtr-rl\s+({NAMES})(?:\s+({NAMES}))?")
OPTION = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")


# ---------------------------------------------------------------- reading a page


def split_page(text: str) -> tuple[list[str], list[str]]:
    """(prose lines, lines of fenced code blocks) of a Markdown page."""
    prose, code, fenced = [], [], False
    for line in text.splitlines():
        if FENCE.match(line.lstrip()):
            fenced = not fenced
            continue
        (code if fenced else prose).append(line)
    return prose, code


def links(text: str) -> list[str]:
    """The targets of a page's Markdown links and images, outside code (a link may wrap onto the next
    line of its paragraph)."""
    prose, _ = split_page(text)
    found = []
    for paragraph in "\n".join(prose).split("\n\n"):
        found += LINK.findall(CODE_SPAN.sub("", paragraph))
    return found


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, markup and punctuation dropped, spaces to hyphens."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link's text stays
    text = text.replace("`", "").replace("*", "").strip().lower()
    text = "".join(c for c in text if c in " -_" or unicodedata.category(c)[0] in "LN")
    return text.replace(" ", "-")


def anchors(text: str) -> set[str]:
    """Every heading's anchor in a page (a repeated heading gets -1, -2, ... as on GitHub)."""
    prose, _ = split_page(text)
    seen: dict[str, int] = {}
    out = set()
    for line in prose:
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if m:
            base = slug(m.group(1))
            n = seen.get(base, 0)
            out.add(base if n == 0 else f"{base}-{n}")
            seen[base] = n + 1
    return out


def broken_links(page: Path, text: str) -> list[str]:
    """Each relative link of ``text`` (the page at ``page``) whose file or anchor does not exist."""
    out = []
    for target in links(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # https:, mailto:, ...: not ours to check
            continue
        path, _, anchor = target.partition("#")
        file = page if not path else (page.parent / path).resolve()
        if not file.exists():
            out.append(f"{target}: no such file {file}")
            continue
        if anchor and file.suffix == ".md" and anchor not in anchors(file.read_text()):
            out.append(f"{target}: no heading #{anchor} in {file.name}")
        elif anchor and file.suffix != ".md":
            out.append(f"{target}: an anchor into a file that is not Markdown")
    return out


def shown_commands(text: str) -> list[tuple[str, str | None, list[str]]]:
    """Each ``egohtr-rl CMD [SUB]`` a page shows, with the options shown with it: on a line of a code
    block (and its indented continuation lines, comments dropped) or inside one inline code span."""
    _, code = split_page(text)
    prose, _ = split_page(text)
    snippets = []
    for i, line in enumerate(code):
        if line.startswith("egohtr-rl "):
            j, parts = i + 1, [line]
            while j < len(code) and code[j].startswith((" ", "\t")) and not code[j].strip().startswith("egohtr-rl"):
                parts.append(code[j])
                j += 1
            snippets.append(" ".join(p.split(" #")[0] for p in parts))
    for paragraph in "\n".join(prose).split("\n\n"):
        spans = (" ".join(m.group(2).split()) for m in CODE_SPAN.finditer(paragraph))
        snippets += [span for span in spans if "egohtr-rl " in span]
    out = []
    for snippet in snippets:
        starts = [m for m in COMMAND.finditer(snippet)]
        for k, m in enumerate(starts):
            end = starts[k + 1].start() if k + 1 < len(starts) else len(snippet)
            out.append((m.group(1), m.group(2), OPTION.findall(snippet[m.end() : end])))
    return out


# ---------------------------------------------------------------- the parser


def subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def options(parser: argparse.ArgumentParser) -> set[str]:
    return {s for a in parser._actions for s in a.option_strings}


def unknown_commands(text: str, parser: argparse.ArgumentParser) -> list[str]:
    """Each command (or option of one) that ``text`` shows and ``parser`` does not have."""
    top = subparsers(parser)
    out = []
    for names, sub, opts in shown_commands(text):
        for name in names.split("|"):
            if name not in top:
                out.append(f"egohtr-rl {name}: no such command (egohtr-rl --help lists {', '.join(top)})")
                continue
            nested = subparsers(top[name])
            if nested and sub is None:  # `egohtr-rl ablate ... --cpu`: an option of one of its subcommands
                known = set().union(*(options(p) for p in nested.values()))
                out += [f"egohtr-rl {name} {o}: no subcommand has this option" for o in opts if o not in known]
                continue
            targets = [top[name]]
            if nested:
                targets = []
                for s in sub.split("|"):
                    if s in nested:
                        targets.append(nested[s])
                    else:
                        out.append(f"egohtr-rl {name} {s}: no such command ({', '.join(nested)})")
            for target in targets:
                out += [f"{target.prog} {o}: no such option" for o in opts if o not in options(target)]
    return out


# ---------------------------------------------------------------- the checker itself


def test_the_link_checker_flags_a_missing_file_and_a_missing_anchor(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "page.md").write_text("# A page\n\n## Measured (2-core CPU)\n")
    readme = tmp_path / "README.md"
    text = (
        "[ok](docs/page.md) [ok anchor](docs/page.md#measured-2-core-cpu) [web](https://example.com/x.md)\n"
        "[gone](docs/nope.md) [bad anchor](docs/page.md#measured) `[in code](docs/nope2.md)` ![a picture\n"
        "over two lines](docs/missing.png)\n"
        "```\n[in a block](docs/nope3.md)\n```\n"
    )
    broken = broken_links(readme, text)
    assert len(broken) == 3, broken
    assert "docs/nope.md" in broken[0] and "#measured" in broken[1] and "docs/missing.png" in broken[2]


def test_the_command_checker_flags_unknown_commands_subcommands_and_options():
    parser = argparse.ArgumentParser(prog="egohtr-rl")
    sub = parser.add_subparsers()
    train = sub.add_parser("train", prog="egohtr-rl train")
    train.add_argument("--cpu", action="store_true")
    nested = sub.add_parser("ablate", prog="egohtr-rl ablate").add_subparsers()
    nested.add_parser("root-noise", prog="egohtr-rl ablate root-noise").add_argument("--sigmas")
    text = (
        "`egohtr-rl train T --cpu` and `egohtr-rl ablate root-noise --sigmas 0,1`, egohtr-rl[ray], `egohtr-rl\n"
        "train --cpus` wrapped\n"
        "```bash\negohtr-rl trian T\negohtr-rl train T --gpu   # --comment-only\n"
        "egohtr-rl ablate root-noise|drift --task T\n   [--sigmas S]\negohtr-rl ablate ... --sigmas S --seeds 5\n```\n"
    )
    unknown = unknown_commands(text, parser)
    assert unknown == [
        "egohtr-rl trian: no such command (egohtr-rl --help lists train, ablate)",
        "egohtr-rl train --gpu: no such option",
        "egohtr-rl ablate drift: no such command (root-noise)",
        "egohtr-rl ablate root-noise --task: no such option",
        "egohtr-rl ablate --seeds: no subcommand has this option",
        "egohtr-rl train --cpus: no such option",  # the code blocks' commands come first, then the prose's
    ], unknown


def test_slugs_are_githubs():
    assert slug("Measured (this repo's 2-core CPU machine)") == "measured-this-repos-2-core-cpu-machine"
    assert slug("Your own clip: one command to a task") == "your-own-clip-one-command-to-a-task"
    assert slug("`env.physics` and `--cpu`") == "envphysics-and---cpu"


# ---------------------------------------------------------------- the pages


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_resolves(page):
    assert broken_links(page, page.read_text()) == []


@pytest.fixture(scope="module")
def cli_parser():
    from egohtr_rl.cli import build_parser

    return build_parser()


def test_the_parser_is_the_one_help_prints(cli_parser):
    """``egohtr-rl --help`` lists exactly the subcommands this test checks the pages against."""
    import contextlib
    import io

    from egohtr_rl.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["--help"]) == 0
    listed = re.search(r"\{([a-z,-]+)\}", out.getvalue()).group(1).split(",")
    assert listed == list(subparsers(cli_parser))


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_command_shown_exists(page, cli_parser):
    text = page.read_text()
    if page.name == "README.md":
        assert len(shown_commands(text)) >= 12  # the README's one line per command is checked
    assert unknown_commands(text, cli_parser) == []


def test_the_readme_fits_on_a_few_screens_and_opens_with_the_two_commands():
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    _, code = split_page(text.split("\n## ", 1)[0])
    assert code[:2] == [
        "pip install -e . && python train.py                 # main job on the shipped demo",
        'pip install -e ".[dev]" && pytest -q                # tests (.ci/run runs ruff check and ruff format --check'
        " first)",
    ]


def section(text: str, heading: str) -> str:
    """The body of the README's ``## heading`` section."""
    return text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]


def test_the_readme_status_is_one_short_row_per_stage():
    """Each stage's state, headline figure (with its machine) and a link; no cell over 30 words."""
    rows = [line for line in section((REPO / "README.md").read_text(), "Status").splitlines() if line.startswith("|")]
    header = [c.strip() for c in rows[0].strip("|").split("|")]
    assert header == ["stage", "state", "headline figure (machine)", "more"] and set(rows[1]) <= set("|-")
    assert len(rows[2:]) >= 10
    for row in rows[2:]:
        cells = [c.strip() for c in CODE_SPAN.sub("code", row).strip("|").split(" | ")]
        assert len(cells) == 4 and all(len(c.split()) <= 30 for c in cells), row
        assert re.search(r"\((CPU|one (H100|H200)[^)]*)\)$", cells[2]), f"no machine named: {cells[2]}"
        assert LINK.search(cells[3]), f"no link: {row}"


def test_the_readme_tests_section_says_how_what_and_how_long():
    tests = section((REPO / "README.md").read_text(), "Tests")
    assert "pytest -q" in tests and "What they need" in tests and "chromium" in tests
    assert re.search(r"\*\*Suite time:\*\* \d+ min \d+ s on this 2-core machine", tests), tests
    assert len(tests.splitlines()) <= 20  # the history lives in docs/history.md
