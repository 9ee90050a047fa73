"""The README's examples work: its Python example runs, its command lines parse, its links resolve."""
from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
MAX_README_LINES = 200          # issue 19: a five-minute README


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_is_short():
    n = len(README.read_text().splitlines())
    assert n <= MAX_README_LINES, f"README.md has {n} lines, at most {MAX_README_LINES}: move material into docs/"


def test_readme_keeps_the_two_setup_commands_ci_runs():
    text = README.read_text()
    assert "python3 dev.py run" in text and "python3 dev.py test" in text
    assert "exec python3 dev.py test" in (ROOT / ".ci" / "run").read_text()


def test_readme_links_point_at_files_of_the_repository():
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", README.read_text()):
        if re.match(r"[a-z]+://", target):
            continue
        assert (ROOT / target).exists(), f"README.md links to {target}, which does not exist"


def test_readme_command_lines_parse():
    from cvt_sim.cli import build_parser
    ap = build_parser()
    n = 0
    for block in _blocks("bash"):
        for line in block.splitlines():
            line = line.split("#", 1)[0].strip()
            m = re.match(r"(?:\.venv/bin/)?cvt-sim\s+(.*)", line)
            if not m:
                continue
            args = shlex.split(m.group(1))
            try:
                ap.parse_args(args)
            except SystemExit as exc:
                pytest.fail(f"README command does not parse (exit {exc.code}): cvt-sim {m.group(1)}")
            n += 1
    assert n >= 10, "the README's command-line section went missing"


@pytest.mark.slow
def test_readme_python_example_runs(tmp_path, monkeypatch, capsys):
    (code,) = _blocks("python")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {"__name__": "__readme__"})
    out = capsys.readouterr().out
    assert "settled" in out and "efficiency" in out, out
    assert (tmp_path / "run.npz").is_file()
