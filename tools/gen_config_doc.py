"""Write docs/configuration.md from the configuration schema.

    python tools/gen_config_doc.py           # (re)write the file
    python tools/gen_config_doc.py --check   # exit 1 if the committed file is out of date
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from taichi_ocl.config_doc import markdown

TARGET = Path(__file__).resolve().parents[1] / "docs" / "configuration.md"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check that it is up to date")
    args = parser.parse_args(argv)
    text = markdown()
    if args.check:
        current = TARGET.read_text() if TARGET.exists() else ""
        if current != text:
            sys.stderr.write(f"{TARGET} is out of date: run python tools/gen_config_doc.py\n")
            return 1
        return 0
    TARGET.write_text(text)
    sys.stdout.write(f"written: {TARGET}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
