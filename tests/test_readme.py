import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# the README's snippets, and the docs' (the on-disk format's lives in docs/dataset.md)
DOCUMENTS = [ROOT / "README.md", ROOT / "docs" / "dataset.md"]


def snippet(containing: str, document: Path = DOCUMENTS[0]) -> str:
    blocks = re.findall(r"```python\n(.*?)```", document.read_text(), re.S)
    (block,) = [b for b in blocks if containing in b]
    return block


def test_format_snippet_runs(tiny_data, capsys):
    exec(snippet("cells.npz", DOCUMENTS[1]).replace('"DATA"', repr(str(tiny_data))), {})
    out = capsys.readouterr().out
    assert "box float64" in out and "hint_text" in out and "The pose is" in out


def test_localize_snippet_runs(tiny_data, tiny_models, capsys):
    coarse, fine = tiny_models
    code = snippet("Localizer")
    code = code.replace('"DATA"', repr(str(tiny_data)))
    code = code.replace('"RUN/coarse.pt"', repr(str(coarse))).replace(
        '"RUN/fine.pt"', repr(str(fine))
    )
    exec(code, {})
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0] == "'pavement' sidewalk None on-top None"
    assert lines[1] == "'grey lamp post' lamp gray west None"
    assert len(lines) == 12 and lines[2].startswith("1 (")


def test_localize_command_prints_the_reading_shown(tiny_data, tiny_models, capsys):
    import shlex

    from text2pos import cli

    readme = DOCUMENTS[0].read_text()
    command, shown = re.search(
        r"```bash\n(text2pos localize .*?)```.*?```\n(Read as:.*?)```", readme, re.S
    ).groups()
    argv = shlex.split(command.replace("\\\n", " "))[1:]
    coarse, fine = tiny_models
    paths = {
        "demo_out/data": str(tiny_data),
        "demo_out/run/coarse.pt": str(coarse),
        "demo_out/run/fine.pt": str(fine),
    }
    assert cli.main([paths.get(a, a) for a in argv]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith(shown), (printed, shown)
    assert "| rank | x (m) | y (m) | scene | cell | score |" in printed
