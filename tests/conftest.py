"""Shared by every test folder: the helper modules beside this file are importable
(``impedance_strategies``: the hypothesis strategy of any valid impedance parameter set)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))
