"""docs/paper-map.md names, for every equation, code that exists and carries the equation's number."""

import importlib
import inspect
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _rows():
    rows = {}
    for line in (ROOT / "docs/paper-map.md").read_text().splitlines():
        m = re.match(r"\|\s*(\d+|Table 1|Sec\. IV)\s*\|[^|]*\|([^|]*)\|", line)
        if m:
            rows[m.group(1)] = re.findall(r"`(heliid\.[\w.]+)`", m.group(2))
    return rows


def _resolve(dotted: str):
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(dotted)


def test_every_equation_is_mapped():
    rows = _rows()
    assert [str(n) for n in range(1, 33)] == [k for k in rows if k.isdigit()]
    assert "Table 1" in rows and "Sec. IV" in rows


def test_mapped_code_exists_and_cites_the_equation():
    for eq, targets in _rows().items():
        assert targets, f"eq. {eq}: no code named"
        cited = False
        for dotted in targets:
            obj = _resolve(dotted)
            module = inspect.getmodule(obj) or obj
            src = inspect.getsource(module)
            if not eq.isdigit():
                cited = True
                continue
            n = int(eq)
            for m in re.finditer(r"eqs?\.\s*([0-9][0-9,\s\-–and]*)", src):
                nums = set()
                for a, b in re.findall(r"(\d+)\s*[-–]\s*(\d+)", m.group(1)):
                    nums.update(range(int(a), int(b) + 1))
                nums.update(int(x) for x in re.findall(r"\d+", m.group(1)))
                if n in nums:
                    cited = True
                    break
        assert cited, f"eq. {eq}: none of {targets} carries an 'eq. {eq}' comment"
