"""Reading a TOML file with one clear error line for a missing file or bad syntax."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from rollo.errors import RolloError


def read_toml(path: Path, error: type[RolloError]) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text())
    except OSError as exc:
        raise error(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not a text file (TOML expected)") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None


__all__ = ["read_toml"]
