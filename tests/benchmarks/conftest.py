"""benchmarks/ is a folder of scripts, not an installed package: its tests import it as ``benchmarks.<module>``
from the repository root, as the scripts import each other."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
