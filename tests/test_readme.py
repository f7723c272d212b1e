import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def snippet(containing: str) -> str:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    (block,) = [b for b in blocks if containing in b]
    return block


def test_format_snippet_runs(tiny_data, capsys):
    exec(snippet("cells.npz").replace('"DATA"', repr(str(tiny_data))), {})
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
