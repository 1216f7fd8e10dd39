"""The product speaks of the project alone: README, docs, code, tests, benchmarks and scripts name
no working history (who worked when, which tracker item asked for what). That belongs to git. The
words are assembled from pieces so that this file checks itself too."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCANNED = ["README.md", "docs", "mjx_mbrl", "tests", "benchmarks", "experiments", "scripts"]
SUFFIXES = {".py", ".md", ".sh", ".txt", ".toml", ".cfg", ".json", ".yaml", ".yml"}
# pytest's fixture scope is an API word, not history
ALLOWED = [re.compile(r"""scope=["']""" + "sess" + r"""ion["']""")]
FORBIDDEN = re.compile(r"(?<![a-z])(" + "|".join(["iss" + r"ues?\b", "sess" + r"ions?\b", "vis" + r"it\w*"]) + ")",
                       re.IGNORECASE)


def files(root: Path) -> list[Path]:
    out = []
    for name in SCANNED:
        p = root / name
        if p.is_file():
            out.append(p)
        elif p.is_dir():
            out += [f for f in sorted(p.rglob("*")) if f.is_file() and f.suffix in SUFFIXES
                    and "__pycache__" not in f.parts]
    return out


def offences(root: Path) -> list[str]:
    """'path:line: text' for every forbidden word in a scanned file's text or in its path."""
    found = []
    for f in files(root):
        rel = f.relative_to(root).as_posix()
        if FORBIDDEN.search(rel):
            found.append(f"{rel}: (file name)")
        for i, line in enumerate(f.read_text(errors="replace").splitlines(), 1):
            for a in ALLOWED:
                line = a.sub("", line)
            if FORBIDDEN.search(line):
                found.append(f"{rel}:{i}: {line.strip()[:120]}")
    return found


def test_the_tree_names_no_working_history():
    found = offences(ROOT)
    assert not found, "history words (git keeps history):\n" + "\n".join(found)


def test_a_planted_word_is_caught(tmp_path):
    """Each form is caught in text and in a file name; the pytest fixture scope is not."""
    (tmp_path / "docs").mkdir()
    (tmp_path / "mjx_mbrl").mkdir()
    (tmp_path / "README.md").write_text("clean\n")
    assert offences(tmp_path) == []
    (tmp_path / "mjx_mbrl" / "a.py").write_text('@pytest.fixture(scope="' + "sess" + 'ion")\n')
    assert offences(tmp_path) == []
    plants = ["(" + "iss" + "ue 16; the rough simulator)", "the thirteenth " + "sess" + "ion",
              "GPU " + "vis" + "it 5", "see the " + "iss" + "ue's goal"]
    for k, text in enumerate(plants):
        (tmp_path / "docs" / f"p{k}.md").write_text("fine\n" + text + "\n")
    found = offences(tmp_path)
    assert [f.split(":")[0] for f in found] == [f"docs/p{k}.md" for k in range(len(plants))]
    assert all(":2:" in f for f in found)
    (tmp_path / "docs" / ("gpu_" + "vis" + "it3.sh")).write_text("echo\n")
    assert any(f.endswith("(file name)") for f in offences(tmp_path))
