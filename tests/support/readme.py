"""README.md's code blocks, for the tests that run them: the ```python blocks, and the command lines of the
```bash blocks (continuation lines joined, comments dropped, split as a shell would)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"


def blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README.read_text(), flags=re.S)


def commands(program: str | None = None) -> list[list[str]]:
    """Every command of the bash blocks as argv (``program`` given: only its commands)."""
    out = []
    for block in blocks("bash"):
        for line in block.replace("\\\n", " ").splitlines():
            argv: list[str] = []
            for word in shlex.split(line, comments=True) + ["&&"]:
                if word != "&&":
                    argv.append(word)
                    continue
                if argv and (program is None or argv[0] == program):
                    out.append(argv)
                argv = []
    return out
