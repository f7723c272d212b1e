import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_format_snippet_runs(tiny_data, capsys):
    snippet = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
    exec(snippet.replace('"DATA"', repr(str(tiny_data))), {})
    out = capsys.readouterr().out
    assert "box float64" in out and "hint_text" in out and "The pose is" in out
